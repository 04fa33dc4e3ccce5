"""The binary mode's fingerprint: one digest of what a short default flight on the ARM firmware
computes (every flight row's fields, the whole event trace, the PWM writes, the CPU's cycle count
and the ISR costs), for holding a speed change to the same bytes, pure and compiled:

    python tools/arm_fingerprint.py [--seconds 3]          # in the checkout (pure Python)
    python /tmp/qc/tools/arm_fingerprint.py                # in a compiled copy (tools/build_inplace.py)

It prints the digest's first 16 hex digits with the row and trace counts, and the CPU time the
flight took (a speed figure only in a quiet moment: docs/speed.md). docs/speed.md records the
digest of the shipped ELF; a change to the firmware moves it, a speed change must not.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_arm import _kw  # noqa: E402  (the bench's flight: the same scenario inputs and seed)

from quadhil.arm_emulation import ArmEmulation  # noqa: E402
from quadhil.scenario import load_scenario  # noqa: E402


def row_fields() -> list[str]:
    """FlightRow's fields in order, from its source (a compiled class has no signature to ask)."""
    import ast

    tree = ast.parse((ROOT / "quadhil" / "emulation.py").read_text())
    cls = next(n for n in ast.walk(tree) if isinstance(n, ast.ClassDef) and n.name == "FlightRow")
    init = next(n for n in cls.body if isinstance(n, ast.FunctionDef) and n.name == "__init__")
    return [a.arg for a in init.args.args[1:]]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=3.0)
    args = ap.parse_args()
    sc = load_scenario("default")
    emu = ArmEmulation(**_kw(sc))
    c0 = time.process_time()
    rows = emu.run(args.seconds)
    cpu = time.process_time() - c0
    names = row_fields()
    h = hashlib.sha256()
    h.update(repr([[getattr(r, n) for n in names] for r in rows]).encode())
    h.update(repr(list(emu.board.trace)).encode())
    h.update(repr(emu.machine.pwm_codes).encode())
    h.update(repr(emu.machine.counters()["cpu_cycles"]).encode())
    h.update(repr(emu.machine.isr_costs()).encode())
    print(f"fingerprint {h.hexdigest()[:16]} ({len(rows)} rows, {len(emu.board.trace)} trace records; "
          f"{args.seconds:g} s simulated in {cpu:.2f} s CPU)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
