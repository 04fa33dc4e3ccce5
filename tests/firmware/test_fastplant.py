"""The C plant fast path (firmware/fastplant.py, firmware/c/plant_rk4.c): the same bits as
plant/model.py's RK4 step and the emulation's interpolation, a flight identical either way, and
the check refusing a C that differs in one bit."""

from __future__ import annotations

import struct

import pytest

from firmware import fastplant

NATIVE = fastplant.load()
needs_c = pytest.mark.skipif(NATIVE is None, reason=f"no C plant here: {fastplant.why_not()}")


@needs_c
def test_c_step_and_interpolation_equal_the_python_bit_for_bit_under_every_effect():
    assert fastplant.verify(NATIVE) is None


@needs_c
def test_a_windy_flight_is_identical_with_the_c_or_the_python_plant():
    from quadhil.run import make_emulation
    from quadhil.scenario import load_scenario

    sc = load_scenario("gusty")
    runs = []
    for fast in (False, True):
        emu = make_emulation(sc, seed=1, fast_plant=fast)
        emu.run(3.0)
        cols = emu.columns()
        runs.append({k: struct.pack(f"{len(v)}d", *v.astype(float)) for k, v in cols.items()})
        runs[-1]["plant_state"] = struct.pack("16d", *emu.plant.s)
        assert (emu.plant.interp is not fastplant_py_interp()) is fast
    assert runs[0] == runs[1]


def fastplant_py_interp():
    from quadhil.emulation import _interp_py

    return _interp_py


@needs_c
def test_the_check_finds_a_one_bit_difference(monkeypatch):
    real = fastplant._Native.stepper

    def off_by_one_ulp(self, P, fx):
        step = real(self, P, fx)

        def bad(s, h, *a):
            out = step(s, h, *a)
            out[7] = struct.unpack("d", struct.pack("q", struct.unpack("q", struct.pack("d", out[7]))[0] + 1))[0]
            return out
        return bad

    monkeypatch.setattr(fastplant._Native, "stepper", off_by_one_ulp)
    why = fastplant.verify(NATIVE)
    assert why is not None and "state[7]" in why


def test_disabled_gives_the_python_plant(monkeypatch):
    fastplant.LOADER.reset()
    monkeypatch.setenv("QUADHIL_FASTPATH", "0")
    assert fastplant.make_stepper(None, None) is None and fastplant.make_interpolator() is None
    assert "disabled" in fastplant.why_not()
    fastplant.LOADER.reset()             # the next test builds or loads afresh
