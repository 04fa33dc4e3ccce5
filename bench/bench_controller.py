"""Speed of the fixed-point controller: Python step vs the C reference (ctypes, and the driver).

    python bench/bench_controller.py [N]

Builds the C into a temporary directory with the system compiler. Reports cycles per second of
each and their ratios, measured in this one run (the machine is shared: compare ratios).
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from firmware.control.vectors import sequences, write_csv  # noqa: E402
from firmware.controller import INPUT_FIELDS, OUTPUT_FIELDS, Controller  # noqa: E402


def main() -> int:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 50_000
    cc = shutil.which("cc") or shutil.which("gcc")
    rows = [x for seq in sequences(n, seed=5) for (_, _, x) in seq]

    c = Controller()
    t0 = time.perf_counter()
    for x in rows:
        c.step_list(x)
    py = time.perf_counter() - t0
    print(f"python step_list: {n / py:10.0f} cycles/s  ({py / n * 1e6:.1f} us a cycle)")
    if cc is None:
        print("no C compiler: C figures skipped")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        src = ROOT / "firmware" / "c"
        subprocess.run([cc, "-std=c99", "-O2", "-fPIC", "-shared", "-o", str(tmp / "libqc.so"),
                        str(src / "controller.c")], check=True)
        subprocess.run([cc, "-std=c99", "-O2", "-o", str(tmp / "qc_driver"), str(src / "driver.c"),
                        str(src / "controller.c")], check=True)
        lib = ctypes.CDLL(str(tmp / "libqc.so"))
        lib.qc_state_size.restype = ctypes.c_size_t
        buf = ctypes.create_string_buffer(lib.qc_state_size())
        lib.qc_init(buf)
        cin = (ctypes.c_int32 * len(INPUT_FIELDS))()
        cout = (ctypes.c_int32 * len(OUTPUT_FIELDS))()
        t0 = time.perf_counter()
        for x in rows:
            cin[:] = x
            lib.qc_step(buf, cin, cout)
        ct = time.perf_counter() - t0
        print(f"C via ctypes:     {n / ct:10.0f} cycles/s  ({ct / n * 1e6:.1f} us a cycle, mostly the call)")
        vec = tmp / "v.csv"
        write_csv(vec, n, seed=5)
        t0 = time.perf_counter()
        subprocess.run([str(tmp / "qc_driver"), str(vec)], check=True, stdout=subprocess.DEVNULL)
        dt = time.perf_counter() - t0
        print(f"C driver (CSV in and out): {n / dt:10.0f} cycles/s")
        print(f"ratios: ctypes/python {py / ct:.1f}x, driver/python {py / dt:.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
