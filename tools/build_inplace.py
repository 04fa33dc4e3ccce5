"""Copy this working tree to DEST and compile the mypyc modules there in place (for development
and the benchmarks): the source tree itself never holds compiled modules, so an edited .py is
never shadowed by a stale extension.

    python tools/build_inplace.py DEST [--jobs 2] [--own PATH ...] [--from-installed]

DEST then imports compiled modules first (a C extension wins over a .py in the same folder):
run `cd DEST && python -m pytest ...` or `python bench/...` there. Prints the build's wall time.
Into a DEST built before, mypyc runs again but only the C files that changed are compiled
(setup.py keeps the others' objects in DEST/build/).
--from-installed compiles nothing: it takes the extensions of the installed package (`pip install .`
of this same checkout, as CI has just done), after checking that each compiled module's installed
.py (setuptools puts it beside the extension) equals the copy's.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def copy_tree(dest: Path, own: list[str] | None) -> None:
    """The working tree's files into dest; with `own`, HEAD's committed files plus the working
    tree's version of just those paths (files or folders): a teammate's edit in progress stays out."""
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, check=True,
                           capture_output=True, text=True).stdout.split()
    if dest.exists():
        for p in dest.rglob("*.so"):
            p.unlink()
    for f in files:
        src = ROOT / f
        mine = own is None or any(f == o or f.startswith(o.rstrip("/") + "/") for o in own)
        if mine:
            if not src.is_file():
                continue
            data = src.read_bytes()
        else:
            r = subprocess.run(["git", "show", f"HEAD:{f}"], cwd=ROOT, capture_output=True)
            if r.returncode != 0:
                continue                  # not committed: someone else's new file
            data = r.stdout
        d = dest / f
        d.parent.mkdir(parents=True, exist_ok=True)
        if not d.exists() or d.read_bytes() != data:
            d.write_bytes(data)


PROBE = r"""
import importlib, json, sys
out = {name: importlib.import_module(name).__file__ for name in json.loads(sys.argv[1])}
groups = [m.__file__ for k, m in list(sys.modules.items()) if k.endswith("__mypyc") and getattr(m, "__file__", None)]
print(json.dumps({"modules": out, "groups": groups}))
"""


def copy_installed(dest: Path) -> str | None:
    """The installed package's compiled modules into dest (None), or why not (str)."""
    from importlib.machinery import EXTENSION_SUFFIXES

    sys.path.insert(0, str(dest))
    from quadhil.compiled import MODULES, module_names  # the copy's list (stdlib-only module)

    names = module_names()
    with tempfile.TemporaryDirectory() as cwd:
        r = subprocess.run([sys.executable, "-I", "-c", PROBE, json.dumps(names)], cwd=cwd,
                           capture_output=True, text=True)
    if r.returncode != 0:
        return f"the installed quadhil does not import ({(r.stderr.strip().splitlines() or ['?'])[-1]})"
    found = json.loads(r.stdout.strip().splitlines()[-1])
    copies = []
    for rel, name in zip(MODULES, names):
        so = Path(found["modules"][name])
        if not so.name.endswith(tuple(EXTENSION_SUFFIXES)):
            return f"the installed {name} is not compiled ({so})"
        py = so.with_name(Path(rel).name)
        if not py.is_file() or py.read_bytes() != (dest / rel).read_bytes():
            return f"the installed {rel} is not this checkout's: pip install . again"
        copies.append((so, dest / Path(rel).parent / so.name))
    if not found["groups"]:
        return "the installed quadhil has no mypyc group library"
    copies += [(Path(g), dest / Path(g).name) for g in found["groups"]]
    for src, dst in copies:
        shutil.copy2(src, dst)
    return None


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("dest")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--own", nargs="*", default=None,
                    help="take only these paths from the working tree, everything else from HEAD")
    ap.add_argument("--from-installed", action="store_true",
                    help="copy the installed package's extensions instead of compiling (checked fresh)")
    args = ap.parse_args()
    dest = Path(args.dest).resolve()
    if dest == ROOT or ROOT in dest.parents:
        print("build_inplace: DEST must be outside the repository", file=sys.stderr)
        return 2
    copy_tree(dest, args.own)
    t0 = time.perf_counter()
    if args.from_installed:
        why = copy_installed(dest)
        if why:
            print(f"build_inplace: --from-installed: {why}", file=sys.stderr)
            return 1
        print(f"build_inplace: {dest}: the installed extensions copied in {time.perf_counter() - t0:.1f} s")
        return 0
    env = dict(os.environ)
    env.pop("QUADHIL_PURE", None)
    r = subprocess.run([sys.executable, "setup.py", "-q", "build_ext", "--inplace", "-j", str(args.jobs)],
                       cwd=dest, env=env)
    print(f"build_inplace: {dest} built in {time.perf_counter() - t0:.1f} s (exit {r.returncode})")
    return r.returncode


if __name__ == "__main__":
    raise SystemExit(main())
