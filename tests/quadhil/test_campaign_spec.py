"""Bad campaign specs are one line naming the field, exit 2, before any flight starts; a good
spec expands into the flights it describes, each seed derived from the campaign seed and index."""

from __future__ import annotations

import socket
import textwrap

import numpy as np
import pytest

from quadhil.campaign import draw, spec
from quadhil.cli import main
from tests.quadhil.campaign_cases import needs_extra

GOOD = """\
name = "t"
seed = 11
scenario = "hover"
duration_s = 2.0
[grid]
"param_scale.m" = [0.9, 1.1]
"""


def _run_bad(tmp_path, capsys, text, *extra):
    p = tmp_path / "c.toml"
    p.write_text(textwrap.dedent(text))
    out = tmp_path / "out"
    code = main(["campaign", str(p), "--out", str(out), "--quiet", *extra])
    err = capsys.readouterr().err.strip().splitlines()
    return code, err, out


@pytest.mark.parametrize("text, words", [
    (GOOD + 'colour = "red"\n', "line 7 [grid] colour: unknown input 'colour'"),
    (GOOD.replace("[grid]", 'bogus = 1\n[grid]'), "line 5 bogus: unknown key 'bogus'"),
    (GOOD + '"param.VDD" = []\n', '[grid] param.VDD: param.VDD: empty grid'),
    (GOOD + '"param.VDD" = { linspace = [10, 12, 0] }\n', "empty grid (linspace with n = 0)"),
    (GOOD + '"param.mass" = [1.0]\n', "unknown constant 'mass'"),
    (GOOD + '"tunable.KP_ROLL" = [500.0]\n', "tunable.KP_ROLL = 500: must be within 0..200"),
    (GOOD + '"effect.ground_effect.radius" = [0.3]\n', "effect 'ground_effect' has no parameter 'radius'"),
    (GOOD + '"wing.span" = [1]\n', "unknown input 'wing.span'"),
    (GOOD + '[random]\ndraws = 3\n"param_scale.Ixx" = { uniform = [1.2, 0.8] }\n', "the range is empty"),
    (GOOD + '[random]\ndraws = 3\n"param_scale.Ixx" = { uniform = [-0.5, 1.5] }\n',
     "param_scale.Ixx = -0.5: must be > 0"),
    (GOOD + '[random]\ndraws = 3\n"param_scale.Ixx" = { normal = [1.0, 0.1] }\n', "can draw"),
    (GOOD + '[random]\ndraws = 3\n"param_scale.Ixx" = { choice = [] }\n', "nothing to draw from"),
    (GOOD + '[random]\n"param_scale.Ixx" = { uniform = [0.9, 1.1] }\n', "[random] needs draws = N"),
    (GOOD + '[random]\ndraws = 2\n"sensor.imu_noise_deg" = { poisson = [1, 2] }\n', "a draw is one of"),
    (GOOD.replace('"hover"', '"no-such-scenario"'), "unknown scenario 'no-such-scenario'"),
    (GOOD + '"rc_loss.start_s" = [1.0]\n', "rc_loss needs a stick scenario"),
    (GOOD.replace("seed = 11", 'measure = ["speed_of_light"]'), "unknown figure 'speed_of_light'"),
    (GOOD + '"wind.force_n" = [30.0]\n', "wind.force_n = 30: must be within 0..20 N"),
    (GOOD + '"wind.speed_m_s" = [3.0]\n', "unknown wind setting 'speed_m_s' (known: force_n,"),
    (GOOD + '"wind.gust_period_s" = [0.0]\n', "wind.gust_period_s = 0: must be >= 0.001 s"),
    (GOOD + '"wind.force_n" = [0.2]\n[fixed]\n"wind.start_s" = 5.0\n"wind.end_s" = 2.0\n',
     "wind.end_s = 2 is not after wind.start_s = 5"),
    (GOOD + '"disturbance.roll_nm" = [-25.0]\n', "disturbance.roll_nm = -25: must be within -20..20 N m"),
    (GOOD + '[random]\ndraws = 3\n"disturbance.yaw_nm" = { normal = [0.0, 0.01] }\n', "can draw"),
    (GOOD + '"disturbance.torque_nm" = [0.1]\n', "unknown disturbance setting 'torque_nm'"),
    (GOOD + '"sensor.ir_dropout_s" = [-1.0]\n', "sensor.ir_dropout_s = -1: must be >= 0"),
    pytest.param(GOOD + '"param.m" = [1.0]\n', "", marks=needs_extra),   # param.m and param_scale.m together: allowed, scale applies on top
])
def test_a_bad_spec_is_one_line_naming_the_field_exit_2_and_no_flight(tmp_path, capsys, text, words):
    code, err, out = _run_bad(tmp_path, capsys, text, "--workers", "1")
    if not words:        # the control case: this spec is good (flown: 4 flights of 2 s)
        assert code == 0, err
        return
    assert code == 2, err
    assert len(err) == 1 and err[0].startswith("quadhil campaign: error:"), err
    assert words in err[0], err[0]
    assert not (out / "flights").exists()


@needs_extra
def test_an_unreachable_scheduler_is_exit_2_before_any_flight(tmp_path, capsys):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()          # nothing listens there now
    code, err, out = _run_bad(tmp_path, capsys, GOOD, "--scheduler", f"tcp://127.0.0.1:{port}")
    assert code == 2 and len(err) == 1 and "unreachable" in err[0] and f"127.0.0.1:{port}" in err[0], err
    assert not any((out / "flights").glob("*.json"))


def test_workers_and_scheduler_together_are_refused(tmp_path, capsys):
    code, err, _ = _run_bad(tmp_path, capsys, GOOD, "--workers", "2", "--scheduler", "tcp://127.0.0.1:1")
    assert code == 2 and "not allowed with argument" in err[0]


def test_grid_draws_and_replicates_expand_in_index_order_with_derived_seeds():
    text = GOOD.replace('scenario = "hover"\n', "replicates = 2\n") + '"param.VDD" = [10.5, 11.0, 11.5]\n' \
        + '[random]\ndraws = 2\n"sensor.imu_noise_deg" = { uniform = [0.01, 0.1] }\n'
    camp = spec.parse(text, "mem.toml")
    flights = draw.flights(camp)
    assert len(flights) == camp.n_flights == 2 * 3 * 2 * 2
    assert [f["index"] for f in flights] == list(range(24))
    # the first grid key varies slowest, replicates fastest
    assert [f["inputs"]["param_scale.m"] for f in flights[:12]] == [0.9] * 12
    assert [f["inputs"]["param.VDD"] for f in flights[:4]] == [10.5] * 4
    assert [f["replicate"] for f in flights[:4]] == [0, 1, 0, 1]
    # seeds: SeedSequence([campaign seed, index]), one 32-bit word; all distinct
    assert [f["seed"] for f in flights] == [int(np.random.SeedSequence([11, i]).generate_state(1)[0])
                                            for i in range(24)]
    assert len({f["seed"] for f in flights}) == 24
    # the same draws at every grid point (common random numbers), different between draws
    noise = [f["inputs"]["sensor.imu_noise_deg"] for f in flights]
    assert noise[0] == noise[1] == noise[4] == noise[12] and noise[0] != noise[2]
    assert all(0.01 <= v <= 0.1 for v in noise)
    # another campaign seed: other seeds and other draws
    other = draw.flights(spec.parse(text.replace("seed = 11", "seed = 12"), "mem.toml"))
    assert other[0]["seed"] != flights[0]["seed"] and other[0]["inputs"] != flights[0]["inputs"]


def test_a_scenario_fixed_and_varied_at_once_is_refused_and_varied_alone_is_read():
    from quadbase.errors import InputError

    with pytest.raises(InputError, match="fixed .* and varied"):
        spec.parse(GOOD + 'scenario = ["hover", "steps"]\n', "mem.toml")
    camp = spec.parse(GOOD.replace('scenario = "hover"\n', "") + 'scenario = ["hover", "steps"]\n', "mem.toml")
    assert sorted(camp.scenarios) == ["hover", "steps"] and "name = \"steps\"" in camp.scenarios["steps"]
    assert {f["scenario"]["name"] for f in draw.flights(camp)} == {"hover", "steps"}
