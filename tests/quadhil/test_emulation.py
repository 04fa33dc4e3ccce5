"""The whole machine: firmware + devices + plant. Determinism, the flight-CSV timing convention
of the rows, both reference paths (injected references, sticks through the RC receiver)."""

import hashlib
import math

import numpy as np
import pytest

from quadhil.emulation import Emulation
from quadbase.errors import InputError

MCLK = 32_000_000


def hover_refs(t):
    return (0.0, 0.0, 0.0, 0.5 if t > 0.5 else 0.0)


def digest(emu):
    h = hashlib.sha256()
    for name, log in sorted(emu.uart_log.items()):
        h.update(name.encode())
        h.update(bytes(log.rx_bytes))
        h.update(log.rx_t.tobytes())
        h.update(bytes(log.tx_bytes))
        h.update(log.tx_t.tobytes())
    return h.hexdigest()


@pytest.fixture(scope="module")
def flight():
    emu = Emulation(references=hover_refs, initial="ground", seed=11)
    rows = emu.run(6.0)
    return emu, rows


def test_same_seed_same_bytes_and_rows_different_seed_differs():
    a = Emulation(references=hover_refs, seed=5)
    b = Emulation(references=hover_refs, seed=5)
    c = Emulation(references=hover_refs, seed=6)
    ra, rb, rc = a.run(1.5), b.run(1.5), c.run(1.5)
    assert digest(a) == digest(b) != digest(c)
    assert [r.z_m for r in ra] == [r.z_m for r in rb]
    assert a.trace.records == b.trace.records
    assert [r.roll_deg for r in ra] != [r.roll_deg for r in rc]



def test_without_the_trace_a_run_flies_the_same_bytes_and_records_nothing():
    """keep_trace=False (a campaign flight): the model never reads its trace, so the rows and
    every byte on the lines are those of the run with it."""
    a = Emulation(references=hover_refs, seed=5)
    b = Emulation(references=hover_refs, seed=5, keep_trace=False)
    a.run(1.5)
    b.run(1.5)
    assert digest(a) == digest(b)
    ca, cb = a.columns(), b.columns()
    assert list(ca) == list(cb) and all(np.array_equal(ca[k], cb[k], equal_nan=True) for k in ca)
    assert len(a.trace) > 100 and len(b.trace) == 0


def test_the_columns_are_the_rows_values_as_numpy_finds_them(flight):
    """Emulation.columns types each column by its field (ROW_INT_FIELDS int64, the rest
    float64): the arrays np.array makes of the rows' values on its own, dtype and bytes."""
    from quadhil.emulation import ROW_FIELDS, ROW_INT_FIELDS

    emu, rows = flight
    cols = emu.columns()
    assert list(cols) == list(ROW_FIELDS)
    assert {k for k, v in cols.items() if v.dtype == np.int64} == ROW_INT_FIELDS
    for name, v in cols.items():
        found = np.array([getattr(r, name) for r in rows])
        assert v.dtype == found.dtype and v.tobytes() == found.tobytes(), name

def test_the_firmware_takes_off_and_holds_the_reference_height(flight):
    emu, rows = flight
    # the wiring, not the controller's tuning (that is docs/controller.md's and quadhil run's
    # business): off the ground, near the reference, level
    late = [r for r in rows if r.t_s > 4.0]
    assert late and all(abs(r.z_m - 0.5) < 0.15 for r in late)
    assert abs(np.mean([r.z_m for r in late]) - 0.5) < 0.1
    assert all(abs(r.roll_true_deg) < 2.0 and abs(r.pitch_true_deg) < 2.0 for r in late)
    c = emu.summary_counters()
    assert c["overrun_ctrl"] == c["overrun_cycle"] == c["imu_missed_frames"] == 0


def test_rows_follow_the_flight_csv_timing_convention(flight):
    emu, rows = flight
    hz = MCLK
    ks = [r.k for r in rows]
    assert ks == list(range(len(rows)))
    dt = np.diff([r.t_s for r in rows])
    assert np.allclose(dt, 0.01, atol=1e-9)
    fs = emu.trace.by_cycle("imu_frame_start")
    for r in rows[5:50]:
        # t_s: the MTi-G samples the attitude at its preamble's completion
        assert round(r.t_s * hz) == fs[r.k] + round(10 * hz / 115200)
        # the codes in force over most of [t_s, t_s + 10 ms): the previous cycle's output,
        # applied within half a period of t_s (8 ms of frame + the binary's measured 392 us of
        # control after its own frame start: ~1.6 ms before t_s)
        prev = rows[r.k - 1]
        assert (r.code_1, r.code_2, r.code_3, r.code_4) == (prev.out_code_1, prev.out_code_2, prev.out_code_3, prev.out_code_4)
        assert r.t_s - 0.005 < prev.t_pwm_applied_s < r.t_s + 0.005
        assert 8.3 < r.latency_pwm_ms < 8.6
    # the truth is the plant at t_s; the IMU reports it with its bias and noise
    err = np.array([r.roll_deg - r.roll_true_deg for r in rows[100:]])
    assert abs(err.std()) < 0.2 and abs(err.mean()) < 1.0


def test_height_samples_are_placed_in_the_rows_they_describe(flight):
    emu, rows = flight
    sonar = [r for r in rows if not math.isnan(r.height_sonar_m)]
    ir = [r for r in rows if not math.isnan(r.height_ir_m)]
    # SRF08 read every 70 ms (its sample is the ping instant), IR every 40 ms
    assert 6.0 / 0.07 - 3 <= len(sonar) <= 6.0 / 0.07 + 1
    assert 6.0 / 0.04 * 0.5 <= len(ir) <= 6.0 / 0.04 + 1
    late = [r for r in sonar if r.t_s > 4.0]
    assert all(abs(r.height_sonar_m - r.z_m) < 0.05 for r in late)


def test_sticks_through_the_rc_receiver_fly_like_references():
    from firmware import tunables

    zmax = tunables.defaults()[25] / 65536

    class Sticks:
        def at(self, t):
            return (-1.0 if t < 0.5 else 2 * 0.5 / zmax - 1, 0.0, 0.0, 0.0, 1.0)

    emu = Emulation(sticks=Sticks(), seed=2)
    rows = emu.run(5.0)
    # one complete set of five pulses per 20 ms RC frame: every other 10 ms cycle
    assert abs(sum(r.rc_valid for r in rows[100:]) - 0.5 * len(rows[100:])) <= 2
    assert abs(rows[-1].ref_height_m - 0.5) < 0.01
    assert abs(rows[-1].z_m - 0.5) < 0.15


def test_rc_signal_loss_is_seen_by_the_firmware():
    from firmware.controller import F_RC_LOST

    class Sticks:
        def at(self, t):
            return (-1.0 if t < 0.5 else 0.0, 0.0, 0.0, 0.0, 1.0)

    emu = Emulation(sticks=Sticks(), seed=2, rc_loss=[(2.0, 3.0)])
    rows = emu.run(3.0)
    from firmware.controller import DESCENT

    assert not any(r.flags & F_RC_LOST for r in rows if 0.1 < r.t_s < 2.0)   # (no RC frame yet before 0.02 s)
    first = min(r.t_s for r in rows if r.flags & F_RC_LOST and r.t_s > 1.0)
    assert 2.05 < first < 2.2                  # the controller's > 100 ms rule, on the TIM captures
    assert all(r.mode == DESCENT for r in rows if 2.3 < r.t_s < 3.0)


def test_bad_arguments_are_input_errors():
    with pytest.raises(InputError):
        Emulation(initial="space")
    with pytest.raises(InputError):
        Emulation(references=hover_refs, sticks=hover_refs)
    with pytest.raises(InputError):
        Emulation().run(-1)


def test_every_telemetry_field_is_available_per_row(flight):
    from firmware.controller import OUTPUT_FIELDS

    emu, rows = flight
    tel = emu.telemetry_columns()
    assert set(tel) == set(OUTPUT_FIELDS)
    assert len(tel["u1_q16"]) == len(rows)
    assert np.array_equal(tel["code1"], [r.out_code_1 for r in rows])
    late = tel["u1_q16"][-100:] / 65536.0
    assert np.all(np.abs(late - 9.81) < 2.0)          # U1 ~ m g in hover (N)


def test_wind_pushes_along_the_earth_axis_it_is_given():
    calm = Emulation(references=hover_refs, seed=3, initial="hover", initial_height_m=0.5)
    windy = Emulation(references=hover_refs, seed=3, initial="hover", initial_height_m=0.5,
                      wind=lambda t: (0.0, 0.3, 0.0))          # 0.3 N towards +y (left)
    rc, rw = calm.run(3.0), windy.run(3.0)
    dy = rw[-1].y_m - rc[-1].y_m
    dx = rw[-1].x_m - rc[-1].x_m
    assert dy > 0.05 and abs(dx) < dy / 3


def test_a_snapshot_continues_exactly_as_the_original_and_independently():
    emu = Emulation(references=hover_refs, seed=8)
    emu.run(1.0)
    snap = emu.snapshot()
    a = [(r.z_m, r.roll_deg, r.code_1) for r in emu.run(1.0)]
    n_after = len(emu.rows)
    b = [(r.z_m, r.roll_deg, r.code_1) for r in snap.run(1.0)]
    assert a == b and len(a) == n_after
    assert digest(emu) == digest(snap) and emu.trace.records == snap.trace.records
    assert len(emu.rows) == n_after                      # running the copy left the original alone


def test_a_snapshot_of_a_stick_flight_reads_its_own_timers():
    """Register hooks are bound to their block: the copy's TIM captures are the copy's."""
    import math as m

    class Sticks:
        def at(self, t):
            return (-1.0 if t < 0.5 else 0.0, 0.3 * m.sin(7.0 * t), 0.0, 0.0, 1.0)

    emu = Emulation(sticks=Sticks(), seed=9)
    emu.run(0.8)
    snap = emu.snapshot()
    a = [(r.z_m, r.code_2, r.rc_valid) for r in emu.run(0.7)]
    b = [(r.z_m, r.code_2, r.rc_valid) for r in snap.run(0.7)]
    assert a == b and sum(x[2] for x in a) > 10


def test_live_sticks_set_between_runs_reach_the_firmware_references():
    from peripherals.rc_receiver import LiveSticks

    live = LiveSticks(throttle=-1.0, mode=1.0)
    emu = Emulation(sticks=live, seed=1)
    emu.run(1.0)
    live.set_sticks(1.0, throttle=0.0, roll=0.5)        # a pilot moves the sticks at t = 1 s
    rows = emu.run(1.0)
    before = [r.ref_roll_deg for r in rows if r.t_s < 0.95]
    after = [r.ref_roll_deg for r in rows if r.t_s > 1.1]
    assert all(abs(v) < 0.2 for v in before)            # the receiver's 1 us jitter: 0.04 deg a us
    assert after and all(v > 1.0 for v in after)        # half the roll stick: a positive roll reference


def test_a_row_keeps_each_value_under_its_column_name():
    """FlightRow's positional constructor and ROW_FIELDS (the CSV's column order) agree."""
    from quadhil.emulation import ROW_FIELDS, FlightRow

    row = FlightRow(*range(len(ROW_FIELDS)), telemetry=[7])
    assert [getattr(row, name) for name in ROW_FIELDS] == list(range(len(ROW_FIELDS)))
    assert row.telemetry == [7] and FlightRow(*range(len(ROW_FIELDS))).telemetry == []


def test_run_raises_the_young_gc_threshold_and_puts_it_back():
    import gc

    from quadhil.emulation import RUN_GC_GEN0

    before = gc.get_threshold()
    seen = []
    emu = Emulation(references=hover_refs, seed=2)
    emu.run(1.0, progress=lambda done, total: seen.append(gc.get_threshold()[0]))
    assert seen == [max(before[0], RUN_GC_GEN0)] and gc.get_threshold() == before


def test_a_flight_that_keeps_no_uart_log_flies_the_same_rows():
    """keep_uart_log=False (a campaign's flights): the logs stay empty and the PC link's frames
    are not built, only their length written; the rows, their PC latencies and the counters are
    those of the flight that keeps everything."""
    a = Emulation(seed=3, initial="hover", initial_height_m=0.5, keep_trace=False)
    b = Emulation(seed=3, initial="hover", initial_height_m=0.5, keep_trace=False, keep_uart_log=False)
    ca, cb = a.columns(a.run(2.0)), b.columns(b.run(2.0))
    assert ca.keys() == cb.keys() and all(np.array_equal(ca[k], cb[k], equal_nan=True) for k in ca)
    assert a.summary_counters() == b.summary_counters()
    assert len(a.uart_log["UART1"].tx_bytes) > 0 and len(a.uart_log["UART0"].rx_t) > 0
    assert all(len(log.rx_t) == len(log.rx_bytes) == len(log.tx_t) == len(log.tx_bytes) == 0
               for log in b.uart_log.values())
