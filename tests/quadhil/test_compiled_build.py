"""The installed build (`pip install .`) is the product: it must run the modules of
quadhil/compiled.py compiled, be a copy of this checkout, and give the golden bytes.

Each check runs the *installed* package in a subprocess (`python -I`, cwd outside the
repository, so neither the source tree nor PYTHONPATH is on the path):
- every MODULES entry is a compiled extension and no other module is;
- every file of the installed packages equals this checkout's (setuptools installs each
  compiled module's .py beside its extension; a stale install fails with "pip install . again");
- the three golden scenarios of test_golden_hashes.py give golden_hashes.json's hashes.
A pure install (QUADHIL_PURE=1 pip install .) fails the compiled checks unless QUADHIL_PURE=1
is also set when the tests run (then they are skipped); no install at all fails.
One more test builds a small C extension with setup.py's build_ext (ParallelBuildExt), needing
no install: a second build compiles only the C files that changed."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import pytest

from quadhil import compiled       # the checkout's module list (the tests import the source tree)
from tests.quadhil import test_golden_hashes as golden

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("quadhil", "firmware", "peripherals", "plant", "hil")
PURE_OK = os.environ.get("QUADHIL_PURE", "") in ("1", "true", "yes")


# Run in the child: where the installed packages are, which modules are extensions, every file.
PROBE = r"""
import hashlib, importlib, importlib.machinery, json, sys
from pathlib import Path
names = json.loads(sys.argv[1])
packages = json.loads(sys.argv[2])
try:
    import quadhil
except ImportError as e:
    print(json.dumps({"missing": str(e)}))
    raise SystemExit(0)
out = {"roots": {}, "compiled": {}, "files": {}, "extensions": [], "unimportable": {}}
ext = tuple(importlib.machinery.EXTENSION_SUFFIXES)
for pkg in packages:
    root = Path(importlib.import_module(pkg).__file__).resolve().parent
    out["roots"][pkg] = str(root)
    for p in sorted(root.rglob("*")):
        if not p.is_file() or "__pycache__" in p.parts:
            continue
        rel = p.relative_to(root.parent).as_posix()
        if p.name.endswith(ext):
            out["extensions"].append(rel)
        else:
            out["files"][rel] = hashlib.sha256(p.read_bytes()).hexdigest()
for name in names:
    try:
        f = getattr(importlib.import_module(name), "__file__", "") or ""
    except ImportError as e:                       # an older install: the module is not there
        out["unimportable"][name] = str(e)
        continue
    out["compiled"][name] = f.endswith(ext)
print(json.dumps(out))
"""

# Run in the child: the golden scenarios through the installed package.
HASHES = r"""
import importlib.util, json, sys
spec = importlib.util.spec_from_file_location("golden_probe", sys.argv[1])
mod = importlib.util.module_from_spec(spec)
spec.loader.exec_module(mod)
import contextlib, io, tempfile
import quadhil.cli
hashes = {sc: mod.run_hashes(sc, d) for sc, d in mod.CASES}
with tempfile.TemporaryDirectory() as d, contextlib.redirect_stdout(io.StringIO()):
    quadhil.cli.main(["run", "--duration", "0.5", "--out", d + "/run", "--quiet", "--no-plots"])
    summary = json.load(open(d + "/run/summary.json"))
print(json.dumps({"cli": quadhil.cli.__file__, "hashes": hashes, "summary_compiled": summary["run"].get("compiled")}))
"""


def run_installed(script: str, *args: str, python: str = sys.executable, timeout: float = 300) -> dict[str, Any]:
    """Run `script` with the installed package: `python -I`, cwd a fresh temporary folder."""
    with tempfile.TemporaryDirectory() as cwd:
        res = subprocess.run([python, "-I", "-c", script, *args], cwd=cwd, capture_output=True,
                             text=True, timeout=timeout)
    assert res.returncode == 0, f"the installed quadhil failed:\n{res.stderr[-3000:]}"
    return json.loads(res.stdout.strip().splitlines()[-1])


def probe_installed(python: str = sys.executable) -> dict[str, Any]:
    """Where `python` imports quadhil from ({"missing": why} when it does not), which of this
    checkout's MODULES it runs compiled, its extension files, the sha256 of every other file."""
    return run_installed(PROBE, json.dumps(compiled.module_names()), json.dumps(PACKAGES), python=python)


def is_source_tree(info: dict[str, Any]) -> bool:
    return any(Path(r) == ROOT or ROOT in Path(r).parents for r in info["roots"].values())


def not_compiled(info: dict[str, Any]) -> list[str]:
    return [n for n, c in info["compiled"].items() if not c]


def unlisted_extensions(info: dict[str, Any]) -> list[str]:
    listed = {p[:-3] for p in compiled.MODULES}
    return [e for e in info["extensions"] if e.split(".", 1)[0] not in listed]


def stale_files(info: dict[str, Any]) -> list[str]:
    """Files of the installed packages that differ from this checkout's, then this checkout's
    .py files of those packages that are not installed."""
    files = info["files"]
    differ = [rel for rel, digest in files.items()
              if not (ROOT / rel).is_file() or hashlib.sha256((ROOT / rel).read_bytes()).hexdigest() != digest]
    missing = [p.relative_to(ROOT).as_posix() for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))
               if "__pycache__" not in p.parts and p.relative_to(ROOT).as_posix() not in files]
    return differ + missing


@pytest.fixture(scope="module")
def installed() -> dict[str, Any]:
    info = probe_installed()
    if "missing" in info:
        pytest.fail(f"quadhil is not installed for {sys.executable} ({info['missing']}): pip install . first",
                    pytrace=False)
    if info["unimportable"]:
        name, why = next(iter(info["unimportable"].items()))
        pytest.fail(f"the installed quadhil is not this checkout: {name} does not import ({why}): "
                    "pip install . again", pytrace=False)
    if is_source_tree(info):
        pytest.fail(f"the installed quadhil is this source tree ({info['roots']['quadhil']}: an editable "
                    "install?): pip install . (not -e)", pytrace=False)
    return info


def require_compiled(info: dict[str, Any]) -> None:
    if not any(info["compiled"].values()):
        if PURE_OK:
            pytest.skip("the installed quadhil is pure Python and QUADHIL_PURE=1 is set: nothing compiled to check")
        pytest.fail("the installed quadhil is pure Python (built with QUADHIL_PURE=1?): pip install . again "
                    "with a C compiler, or set QUADHIL_PURE=1 to skip the compiled checks", pytrace=False)


def test_every_listed_module_is_compiled_and_no_other(installed):
    require_compiled(installed)
    pure = not_compiled(installed)
    if pure:
        pytest.fail(f"the installed quadhil runs {', '.join(pure)} as Python although quadhil/compiled.py "
                    "lists them: pip install . again", pytrace=False)
    extra = unlisted_extensions(installed)
    if extra:
        pytest.fail(f"the installed quadhil has compiled modules that quadhil/compiled.py does not list "
                    f"(a stale build/ folder?): {', '.join(extra)}: rm -rf build && pip install . again",
                    pytrace=False)


def test_the_installed_copy_is_this_checkout(installed):
    stale = stale_files(installed)
    if stale:
        pytest.fail(f"the installed quadhil is not this checkout ({len(stale)} files differ or are missing, "
                    f"e.g. {', '.join(stale[:3])}): pip install . again", pytrace=False)


def test_the_installed_build_gives_the_golden_hashes(installed):
    require_compiled(installed)
    got = run_installed(HASHES, str(Path(golden.__file__).resolve()))
    assert not (Path(got["cli"]).resolve() == ROOT or ROOT in Path(got["cli"]).resolve().parents)
    assert got["summary_compiled"] == "all", f"summary.json's run.compiled is {got['summary_compiled']!r}"
    want = json.loads(golden.GOLDEN.read_text())
    for scenario, _ in golden.CASES:
        assert got["hashes"][scenario] == want[scenario], (
            f"{scenario}: the installed (compiled) build's bytes differ from golden_hashes.json "
            "although the source tree's may not: a compiled module computes differently")


def _build_probe(build_ext_class, src: Path) -> dict[str, int]:
    """Build a two-file C extension in src with setup.py's build_ext; {object name: mtime_ns}."""
    from setuptools import Distribution, Extension

    dist = Distribution({"ext_modules": [Extension("kept_probe", sources=[str(src / "a.c"), str(src / "b.c")],
                                                   include_dirs=[str(src / "inc")])]})
    cmd = build_ext_class(dist)
    cmd.build_lib, cmd.build_temp, cmd.parallel = str(src / "lib"), str(src / "temp"), 2
    cmd.ensure_finalized()
    cmd.run()
    return {o.name: o.stat().st_mtime_ns for o in sorted((src / "temp").rglob("*.o"))}


@pytest.mark.skipif(not (shutil.which("cc") or shutil.which("gcc")), reason="no C compiler")
def test_a_second_build_compiles_only_the_c_that_changed(tmp_path, monkeypatch):
    """setup.py's ParallelBuildExt keeps an object whose source, headers and compiler command
    are unchanged (setuptools alone compiles every file of an extension again)."""
    spec = importlib.util.spec_from_file_location("quadhil_setup", ROOT / "setup.py")
    setup_py = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(setup_py)             # not __main__: defines, builds nothing
    monkeypatch.setattr(setup_py, "_say", lambda msg: None)
    later = iter(range(10, 100, 10))

    def write(rel: str, text: str) -> None:
        """text into rel, dated later than every output (file times are coarser than a build)."""
        p = tmp_path / rel
        p.parent.mkdir(exist_ok=True)
        p.write_text(text)
        t = time.time() + next(later)
        os.utime(p, (t, t))

    write("inc/k.h", "#define K 1\n")
    write("a.c", '#include "k.h"\nint a(void) { return K; }\n')
    write("b.c", '#include "k.h"\nint b(void) { return K + 1; }\n')
    first = _build_probe(setup_py.ParallelBuildExt, tmp_path)
    assert set(first) == {"a.o", "b.o"}
    write("a.c", '#include "k.h"\nint a(void) { return K; }\n')   # newer, the same bytes: setuptools
    assert _build_probe(setup_py.ParallelBuildExt, tmp_path) == first      # rebuilds, nothing compiles
    write("b.c", '#include "k.h"\nint b(void) { return K + 2; }\n')
    third = _build_probe(setup_py.ParallelBuildExt, tmp_path)
    assert third["a.o"] == first["a.o"] and third["b.o"] != first["b.o"]
    write("inc/k.h", "#define K 2\n")             # a header: every object again
    fourth = _build_probe(setup_py.ParallelBuildExt, tmp_path)
    assert all(fourth[o] != third[o] for o in fourth)
