"""Which modules are compiled with mypyc, and whether this process is running them compiled.

The emulation's hot path (scheduler, on-chip blocks, main cycle, devices, lazy plant) is plain
typed Python. `pip install .` compiles the modules listed here with mypyc (setup.py) into C
extensions of the same source: the same code, the same bytes (tests/quadhil/test_golden_hashes.py
and tests/quadhil/test_compiled_build.py), faster (docs/speed.md has the figures; docs/design.md
the rules a compiled module keeps).
Anything else, and a checkout imported from the source tree, runs as Python. QUADHIL_PURE=1 at
install time skips the compilation.

This file is read by setup.py without importing the package: keep it free of imports but the
standard library.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys

# repository-relative paths, in dependency order; one place for setup.py, the tests and the bench.
# Only modules that pay for their compile time: firmware/pclink.py (the PC-link codec, 2.6 % of a
# pure flight's time but 17 % of the C mypyc writes) and quadhil/scenario.py (1.3 %, 10 %) run as
# Python; without them the install compiles a third less and the flight runs 3 % slower
# (docs/speed.md, "What the install compiles"). Dropping the other small ones cost 28 %: their
# calls come from compiled code on every cycle.
MODULES: tuple[str, ...] = (
    "quadbase/rounding.py",
    "quadbase/ports.py",
    "firmware/scheduler.py",
    "firmware/trace.py",
    "firmware/mcu/registers.py",
    "firmware/mcu/eic.py",
    "firmware/mcu/uart.py",
    "firmware/mcu/i2c.py",
    "firmware/mcu/adc.py",
    "firmware/mcu/tim.py",
    "firmware/mcu/tb.py",
    "firmware/mcu/prccu.py",
    "firmware/mcu/gpio.py",
    "firmware/str730_board.py",
    "firmware/arm_ports.py",
    "firmware/arm_machine.py",
    "firmware/cycle_record.py",
    "firmware/telemetry_pack.py",
    "firmware/acquisition.py",
    "firmware/sonar_acquisition.py",
    "firmware/adc_acquisition.py",
    "firmware/imu_receiver.py",
    "firmware/rc_input.py",
    "firmware/tasks.py",
    "peripherals/truth.py",
    "peripherals/xsens_protocol.py",
    "peripherals/ground.py",
    "peripherals/rc_receiver.py",
    "peripherals/xsens_mtig.py",
    "peripherals/srf08.py",
    "peripherals/sharp_ir.py",
    "peripherals/power_board.py",
    "quadhil/ramps.py",
    "quadhil/emulation.py",
)


def module_names() -> list[str]:
    return [p[:-3].replace("/", ".") for p in MODULES]


def status() -> dict[str, bool]:
    """module name -> True if this process runs it compiled (a C extension, not a .py). A module
    not imported yet is looked up, not imported (the binary's modules import unicorn)."""
    out = {}
    for name in module_names():
        mod = sys.modules.get(name)
        if mod is not None:
            f = getattr(mod, "__file__", "") or ""
        else:
            spec = importlib.util.find_spec(name)
            f = (spec.origin if spec is not None else "") or ""
        out[name] = not f.endswith((".py", ".pyc"))
    return out


def summary() -> str:
    """'all' | 'none' | 'k of n' modules compiled: for summary.json and the bench."""
    st = status()
    k = sum(st.values())
    return "all" if k == len(st) else "none" if k == 0 else f"{k} of {len(st)}"
