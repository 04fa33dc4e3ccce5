"""Where a compiled flight's time goes, by `perf record` of a child process: own time by
function (mypyc's CPyDef_ names mapped back to module.Class.method), grouped into the compiled
modules' own code, the mypyc runtime, the CPython runtime by kind (interpreted code, allocation,
lookups, calls), the C twins and hooks, unicorn (binary mode) and the rest. Shared by
bench_run.py (the task model) and bench_arm.py (the binary).

The child speaks a small protocol on its stdio: it prints READY once set up (imports and
warm-up done), waits for a line on stdin, flies, prints one JSON line, and waits for another
line before exiting; perf is attached in between, so the profile is the flight alone (not the
start-up, not the interpreter's teardown and its GC).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def perf_why_not() -> str | None:
    if shutil.which("perf") is None:
        return "perf is not installed"
    r = subprocess.run(["perf", "record", "-q", "-o", os.devnull, "--", "true"], capture_output=True, text=True)
    if r.returncode != 0:
        return f"perf record does not work here ({(r.stderr.strip().splitlines() or ['?'])[-1]})"
    return None


def module_prefixes() -> list[tuple[str, str]]:
    """(C name prefix, module) for every compiled module: mypyc names a function
    CPyDef_<module>___<Class>___<method> with the module's shortest unique dotted suffix
    ('.' -> '___'); every suffix is tried, the longest match wins."""
    from quadhil.compiled import module_names

    out = []
    for name in module_names():
        parts = name.split(".")
        for k in range(len(parts)):
            out.append(("___".join(parts[k:]) + "___", name))
    return sorted(out, key=lambda t: -len(t[0]))


def python_name(sym: str, prefixes: list[tuple[str, str]]) -> str | None:
    """CPyDef_uart___Uart____rx_event -> firmware.mcu.uart.Uart._rx_event (None: not a module's)."""
    m = re.match(r"(CPyDef|CPyPy)_(.*)$", sym)
    if not m:
        return None
    rest = m.group(2)
    for prefix, module in prefixes:
        if rest.startswith(prefix):
            tail = rest[len(prefix):]
            cls, sep, meth = tail.partition("___")
            dotted = f"{module}.{cls}.{meth}" if sep else f"{module}.{tail}"
            return dotted + (" (Python-call wrapper)" if m.group(1) == "CPyPy" else "")
    return None


CPYTHON_KINDS = (
    ("garbage collector", r"gc_|visit_|_traverse$|move_unreachable|subtract_refs|update_refs|deduce_unreachable"),
    ("interpreter loop (code still interpreted)", r"_PyEval_|initialize_locals|_PyFrame_|_PyFunction_Vectorcall|"
                                                  r"_PyEvalFramePushAndInit|clear_thread_frame"),
    ("allocation, deallocation", r"Malloc|Free|alloc|dealloc|_New|FromDouble|FromLong|FromSsize|_Pack|"
                                 r"PyObject_GC_|_PyLong_Copy|_Py_Dealloc"),
    ("generic operations (compare, arithmetic, truth, hash on objects)",
     r"[Rr]ich[Cc]ompare|PyNumber_|long_|float_|_add$|_sub$|_mul$|IsTrue|[Hh]ash|PyObject_Not"),
    ("attribute, dict and type lookups", r"[Ll]ookup|GetAttr|SetAttr|GetItem|SetItem|dict_|_PyDict_|"
                                         r"PyType_IsSubtype|_PyObject_GetMethod|unicode"),
    ("calls (vectorcall, arguments)", r"[Cc]all|_PyArg_|Vectorcall|method_"),
)


def group_of(dso: str, sym: str, mapped: str | None) -> str:
    """The share a symbol is counted in: the compiled modules' own code, mypyc's runtime
    library, CPython's runtime by kind, the C twins, the libraries."""
    if mapped is not None:
        return "compiled modules' own code"
    if "__mypyc" in dso:
        return "mypyc runtime (lib-rt, in the extension)"
    if dso.startswith(("libpython", "python")):
        for kind, pattern in CPYTHON_KINDS:
            if re.search(pattern, sym):
                return f"CPython runtime: {kind}"
        return "CPython runtime: other"
    if dso.startswith(("_qcontrol", "_qplant", "libqc-", "libqp")):
        return "C controller and plant"
    if dso.startswith("libunicorn"):
        return "unicorn: the ARM7TDMI's translator, TLB and loop"
    if dso.startswith("[JIT]"):
        return "unicorn: the translated ARM code itself"
    if dso.startswith(("libqclock", "libqmmio", "_qcore")):
        return "the CPU's C hooks (clock, slice, MMIO trampolines: firmware/mcu/c)"
    if dso.startswith(("_ctypes", "libffi")):
        return "ctypes call machinery"
    if dso.startswith(("libm.", "libm-", "libc.", "libc-")):
        return "C library (libc, libm)"
    if "kernel" in dso:
        return "kernel"
    if "multiarray" in dso or "numpy" in dso or "openblas" in dso:
        return "numpy"
    return f"other: {dso}"


def record(argv: list[str], cwd: str, data: Path, freq: int = 4000) -> dict[str, Any] | str:
    """Run the child (argv, the READY protocol above) with perf attached around its flight; its
    JSON result, or why there is no profile."""
    why = perf_why_not()
    if why:
        return why
    child = subprocess.Popen(argv, cwd=cwd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert child.stdin is not None and child.stdout is not None
    if child.stdout.readline().strip() != "READY":
        child.kill()
        return "the profiled child did not start"
    rec = subprocess.Popen(["perf", "record", "-q", "-F", str(freq), "-o", str(data), "-p", str(child.pid)],
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    time.sleep(0.5)                            # perf attached before the flight starts
    child.stdin.write("\n")
    child.stdin.flush()
    r = json.loads(child.stdout.readline())
    rec.send_signal(signal.SIGINT)             # the flight alone: not the interpreter's teardown
    rec.wait()
    child.stdin.write("\n")
    child.stdin.flush()
    child.wait()
    return r


def report(data: Path, title: str, top: int) -> None:
    """Print the profile in `data` (perf.data) by group, by compiled module, top functions and
    top runtime symbols."""
    rep = subprocess.run(["perf", "report", "-i", str(data), "--no-children", "--sort", "dso,sym", "--stdio",
                          "-F", "overhead,dso,sym", "-q", "--percent-limit", "0"], capture_output=True, text=True)
    rows = []
    for line in rep.stdout.splitlines():
        m = re.match(r"\s*([\d.]+)%\s+(\S+(?: tid \d+)?)\s+\[[^\]]+\]\s+(.*?)\s*$", line)
        if m:
            rows.append((float(m.group(1)), m.group(2), m.group(3)))
    if not rows:
        print(f"\n--- {title}: perf gave no samples ({rep.stderr.strip()[-300:]}) ---")
        return
    prefixes = module_prefixes()
    groups: dict[str, float] = defaultdict(float)
    funcs: dict[str, float] = defaultdict(float)
    runtime: dict[str, float] = defaultdict(float)
    for pct, dso, sym in rows:
        mapped = python_name(sym, prefixes)
        g = group_of(dso, sym, mapped)
        groups[g] += pct
        if mapped is not None:
            funcs[mapped] += pct
        elif g.startswith("CPython"):
            runtime[f"{sym} ({g[len('CPython runtime: '):]})"] += pct
        elif g.startswith("mypyc runtime"):
            runtime[f"{sym} (mypyc lib-rt)"] += pct
    total = sum(groups.values()) or 1.0
    print(f"\n--- {title}, own time ---")
    for g, pct in sorted(groups.items(), key=lambda t: -t[1]):
        print(f"  {100 * pct / total:5.1f} %  {g}")
    cpy = sum(pct for g, pct in groups.items() if g.startswith("CPython"))
    print(f"  {100 * cpy / total:5.1f} %  = CPython runtime in all")
    by_module: dict[str, float] = defaultdict(float)
    for name, pct in funcs.items():
        by_module[next((m for m in sorted(set(mod for _, mod in prefixes), key=len, reverse=True)
                        if name.startswith(m + ".")), "?")] += pct
    print("  compiled modules' own code by module: " + ", ".join(
        f"{m} {100 * pct / total:.1f} %" for m, pct in sorted(by_module.items(), key=lambda t: -t[1])))
    print(f"  top {top} compiled functions (module.Class.method):")
    for name, pct in sorted(funcs.items(), key=lambda t: -t[1])[:top]:
        print(f"    {100 * pct / total:5.1f} %  {name}")
    print(f"  top {top} runtime symbols (CPython and mypyc lib-rt: generic work the compiled code asks for):")
    for name, pct in sorted(runtime.items(), key=lambda t: -t[1])[:top]:
        print(f"    {100 * pct / total:5.1f} %  {name}")
