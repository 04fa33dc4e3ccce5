"""Copy this working tree to DEST and compile the mypyc modules there in place (for development
and the benchmarks): the source tree itself never holds compiled modules, so an edited .py is
never shadowed by a stale extension.

    python tools/build_inplace.py DEST [--jobs 2] [--own PATH ...]

DEST then imports compiled modules first (a C extension wins over a .py in the same folder):
run `cd DEST && python -m pytest ...` or `python bench/...` there. Prints the build's wall time.
"""

from __future__ import annotations

import argparse
import os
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


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("dest")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--own", nargs="*", default=None,
                    help="take only these paths from the working tree, everything else from HEAD")
    args = ap.parse_args()
    dest = Path(args.dest).resolve()
    if dest == ROOT or ROOT in dest.parents:
        print("build_inplace: DEST must be outside the repository", file=sys.stderr)
        return 2
    copy_tree(dest, args.own)
    t0 = time.perf_counter()
    env = dict(os.environ)
    env.pop("QUADHIL_PURE", None)
    r = subprocess.run([sys.executable, "setup.py", "-q", "build_ext", "--inplace", "-j", str(args.jobs)],
                       cwd=dest, env=env)
    print(f"build_inplace: {dest} built in {time.perf_counter() - t0:.1f} s (exit {r.returncode})")
    return r.returncode


if __name__ == "__main__":
    raise SystemExit(main())
