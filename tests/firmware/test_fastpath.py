"""The C controller fast path (firmware/fastpath.py): the same numbers as the Python controller,
a flight with identical bytes either way, a safe fallback, and a guard that refuses a C that
has drifted from the Python."""

from __future__ import annotations

import copy

import pytest

from firmware import fastpath
from firmware.controller import Controller, OUT_INDEX

LIB = fastpath.load()
needs_c = pytest.mark.skipif(LIB is None, reason=f"no C fast path here: {fastpath.why_not()}")


@needs_c
def test_c_controller_equals_python_over_the_vector_sequences():
    assert fastpath.verify(LIB, n_vectors=6000) is None


@needs_c
def test_a_flight_gives_identical_bytes_with_either_controller():
    from quadhil.run import make_emulation
    from quadhil.scenario import load_scenario

    sc = load_scenario("default")
    out = []
    for ctrl in (Controller(), fastpath.CController(LIB)):
        emu = make_emulation(sc, seed=3, controller=ctrl)
        emu.run(4.0)
        logs = emu.uart_log
        out.append(([(u.name, bytes(u.rx_bytes), u.tx_t.tobytes(), bytes(u.tx_bytes)) for u in logs.values()]
                    if isinstance(logs, dict) else repr(logs),
                    [r.telemetry for r in emu.rows], [r.code_1 for r in emu.rows]))
        assert emu.board.firmware.ctrl is ctrl
    assert out[0] == out[1]
    assert any(c > 0 for c in out[0][2]), "the flight never spun a motor: the test would prove little"


@needs_c
def test_params_written_directly_or_by_set_param_reach_the_c():
    py, c = Controller(), fastpath.CController(LIB)
    x = [1, 0, 0, 0, 1, 50, 1, 300, 1, 1500, 1500, 1400, 1500, 2000, 0, 11000]
    for _ in range(30):
        assert py.step_list(list(x)) == c.step_list(list(x))
    for ctl in (py, c):
        ctl.params[1] = ctl.params[1] * 2          # a gain doubled by hand (hil/replay does this)
    for _ in range(30):
        assert py.step_list(list(x)) == c.step_list(list(x))
    assert c.mode == py.mode and c.cycle == py.cycle == 60


@needs_c
def test_a_deep_copy_continues_identically_and_independently():
    c = fastpath.CController(LIB)
    x = [1, 1 << 20, 0, 0, 1, 50, 1, 300, 1, 1500, 1500, 1400, 1500, 2000, 0, 11000]
    for _ in range(20):
        c.step_list(list(x))
    d = copy.deepcopy(c)
    a = [c.step_list(list(x)) for _ in range(20)]
    b = [d.step_list(list(x)) for _ in range(20)]
    assert a == b and d.cycle == c.cycle == 40


@needs_c
def test_the_guard_names_the_first_differing_output(monkeypatch):
    real = fastpath.CController.step_list

    def drifted(self, x):
        out = real(self, x)
        if self.cycle == 5:
            out[OUT_INDEX["u1_q16"]] += 1      # a C edited without the Python
        return out

    monkeypatch.setattr(fastpath.CController, "step_list", drifted)
    why = fastpath.verify(LIB, n_vectors=200)
    assert why is not None and "cycle 4" in why and "u1_q16" in why


def test_no_compiler_or_disabled_falls_back_to_python(monkeypatch, tmp_path):
    monkeypatch.setenv("QUADHIL_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("QUADHIL_FASTPATH", raising=False)       # the suite may run with it set
    for env, value, word in (("CC", str(tmp_path / "no-such-cc"), "no-such-cc"), ("QUADHIL_FASTPATH", "0", "disabled")):
        fastpath.LOADER.reset()
        monkeypatch.setenv(env, value)
        ctrl = fastpath.make_controller()
        assert type(ctrl) is Controller
        assert word in fastpath.why_not()
        monkeypatch.delenv(env)
    assert not list(tmp_path.glob("*.so"))
    fastpath.LOADER.reset()             # the next test builds or loads afresh


def test_the_build_time_check_covers_every_edge_sequence():
    from firmware.control.vectors import edge_sequences

    assert fastpath.VERIFY_VECTORS > sum(len(s) for s in edge_sequences())


@needs_c
def test_state_kept_in_c_is_not_shown_as_a_stale_python_copy():
    c = fastpath.CController(LIB)
    x = [1, 1 << 20, 0, 0, 1, 50, 1, 300, 1, 1500, 1500, 1400, 1500, 2000, 0, 11000]
    c.step_list(list(x))
    with pytest.raises(AttributeError, match="keeps 'pid' in C"):
        c.pid
    assert c.cycle == 1 and len(c.params) == len(Controller().params)


@pytest.mark.parametrize("kind", ["extension", "ctypes"])
def test_both_ways_in_build_check_and_copy(kind, tmp_path, monkeypatch):
    monkeypatch.setenv("QUADHIL_CACHE_DIR", str(tmp_path))
    build = fastpath._build_extension if kind == "extension" else fastpath._build_ctypes
    try:
        lib = build()
    except OSError as exc:
        pytest.skip(f"{kind} not built here: {exc}")
    assert lib.kind == kind
    py, c = Controller(), fastpath.CController(lib)
    x = [1, 1 << 20, 0, 0, 1, 50, 1, 300, 1, 1500, 1500, 1400, 1500, 2000, 0, 11000]
    for _ in range(10):
        assert py.step_list(list(x)) == c.step_list(tuple(x))
    d = copy.deepcopy(c)
    assert [c.step_list(x) for _ in range(5)] == [d.step_list(x) for _ in range(5)] == [py.step_list(x) for _ in range(5)]
    assert len(c.py_state()["words"]) > 20 and c.py_state() == d.py_state()
    c.reset()
    assert c.cycle == 0 and c.py_state() != d.py_state()


@needs_c
def test_inputs_are_taken_as_ctypes_takes_them():
    """An int32 input: Python ints masked to 32 bits; a float refused."""
    a, b = fastpath.CController(LIB), fastpath.CController(LIB)
    x = [1, 1 << 20, 0, 0, 1, 50, 1, 300, 1, 1500, 1500, 1400, 1500, 2000, 0, 11000]
    y = list(x)
    y[1] += 1 << 32
    assert a.step_list(x) == b.step_list(y)
    with pytest.raises(TypeError):
        a.step_list(x[:-1] + [1.0])
    with pytest.raises(ValueError):
        a.step_list(x[:-1])


def test_an_extension_that_fails_the_check_is_never_used(tmp_path, monkeypatch):
    monkeypatch.setenv("QUADHIL_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("QUADHIL_FASTPATH", raising=False)
    real = fastpath.verify
    monkeypatch.setattr(fastpath, "verify", lambda lib, n_vectors=fastpath.VERIFY_VECTORS:
                        "drifted" if lib.kind == "extension" else real(lib, n_vectors))
    try:
        fastpath.LOADER.reset()
        lib = fastpath.load()
        if lib is None:
            pytest.skip(f"no compiler here: {fastpath.why_not()}")
        assert lib.kind == "ctypes" and isinstance(fastpath.make_controller(), fastpath.CController)
        assert len(list(tmp_path.glob("_qcontrol-*.mismatch"))) == 1
        assert not list(tmp_path.glob("_qcontrol-*.so"))
    finally:
        fastpath.LOADER.reset()
