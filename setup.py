"""Build: the package as plain Python, plus the emulation's hot modules compiled with mypyc.

The module list is quadhil/compiled.py (read here as a file, not imported). QUADHIL_PURE=1
builds without compiling (every module runs as Python, about 4x slower; docs/speed.md)."""

import ast
import os
from pathlib import Path

from setuptools import setup

HERE = Path(__file__).resolve().parent


def _modules() -> list[str]:
    tree = ast.parse((HERE / "quadhil" / "compiled.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.AnnAssign) and getattr(node.target, "id", "") == "MODULES":
            return list(ast.literal_eval(node.value))
    raise SystemExit("setup.py: quadhil/compiled.py has no MODULES")


ext_modules = []
if os.environ.get("QUADHIL_PURE", "") not in ("1", "true", "yes"):
    from mypyc.build import mypycify

    # mypy's checks are the compiler's input: a type error stops the build (run `mypy` on the
    # same list to see it); --follow-imports=silent: the uncompiled modules are read for types only
    ext_modules = mypycify(["--ignore-missing-imports", "--follow-imports=silent", *_modules()],
                           opt_level="3", multi_file=True)

setup(ext_modules=ext_modules)
