"""Build: the package as plain Python, plus the emulation's hot modules compiled with mypyc.

The module list is quadhil/compiled.py (read here as a file, not imported). QUADHIL_PURE=1
builds without compiling (every module runs as Python, slower: docs/speed.md).
The C compilation runs on every core (QUADHIL_BUILD_JOBS=N to choose): mypyc puts all the
modules' code into one extension of ~36 C files, which setuptools alone compiles one by one."""

import ast
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from importlib.machinery import EXTENSION_SUFFIXES
from pathlib import Path

from setuptools import setup
from setuptools.command.build_ext import build_ext

HERE = Path(__file__).resolve().parent


def _modules() -> list[str]:
    tree = ast.parse((HERE / "quadhil" / "compiled.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.AnnAssign) and getattr(node.target, "id", "") == "MODULES":
            return list(ast.literal_eval(node.value))
    raise SystemExit("setup.py: quadhil/compiled.py has no MODULES")


T0 = time.monotonic()


def _say(msg: str) -> None:
    """A progress line the user sees. pip hides a build backend's output (all of it shows with
    `pip install -v`), and a first install compiles for a minute: the line goes to the terminal
    when there is one, else to stderr (pip's log)."""
    line = f"quadhil build [{time.monotonic() - T0:5.1f} s]: {msg}\n"
    try:
        with open("/dev/tty", "w") as tty:
            tty.write(line)
    except OSError:
        sys.stderr.write(line)


def _jobs(parallel) -> int:
    env = os.environ.get("QUADHIL_BUILD_JOBS", "")
    if env.isdigit() and int(env) > 0:
        return int(env)
    if isinstance(parallel, int) and not isinstance(parallel, bool) and parallel > 0:
        return parallel
    return os.cpu_count() or 1


class ParallelBuildExt(build_ext):
    """build_ext that compiles the C files of one extension in parallel (the compiler is a
    subprocess per file, so threads suffice), then the one-file extensions in parallel."""

    def build_extensions(self) -> None:
        self.check_extensions_list(self.extensions)
        if not self.inplace:
            # `pip install .` builds in the checkout's build/: an extension left there by an older
            # module list (a module taken off it, the old group library) would be installed too
            keep = {os.path.abspath(self.get_ext_fullpath(e.name)) for e in self.extensions}
            for p in Path(self.build_lib).rglob("*"):
                if p.name.endswith(tuple(EXTENSION_SUFFIXES)) and os.path.abspath(p) not in keep:
                    p.unlink()
        jobs = _jobs(self.parallel)
        if jobs < 2:
            self._build_extensions_serial()
            return
        compile_one = self.compiler.compile

        def compile_many(sources, *args, **kwargs):
            if len(sources) < 2:
                return compile_one(sources, *args, **kwargs)
            big_first = sorted(range(len(sources)), key=lambda i: -os.path.getsize(sources[i]))
            _say(f"compiling {len(sources)} C files on {jobs} cores (the largest first)")
            done: dict = {}
            with ThreadPoolExecutor(max_workers=jobs) as pool:
                futures = {pool.submit(compile_one, [sources[i]], *args, **kwargs): i for i in big_first}
                for k, fut in enumerate(as_completed(futures), start=1):
                    done[futures[fut]] = fut.result()
                    if k % max(1, len(sources) // 6) == 0 or k == len(sources):
                        _say(f"  {k}/{len(sources)} C files compiled")
            return [obj for i in range(len(sources)) for obj in done[i]]   # the order asked for

        self.compiler.compile = compile_many
        big = [e for e in self.extensions if len(e.sources) > 1]
        small = [e for e in self.extensions if len(e.sources) <= 1]
        for ext in big:
            with self._filter_build_errors(ext):
                self.build_extension(ext)
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            futures = [(ext, pool.submit(self.build_extension, ext)) for ext in small]
            for ext, fut in futures:
                with self._filter_build_errors(ext):
                    fut.result()


# -O1 rather than mypyc's default -O3: the C compiles in about half the compiler time of -O3 (the
# compiler is most of a first install's time), and the emulation runs within a few per cent of it
# (docs/speed.md, "What the install compiles"); -g0: no debug info to write
OPT_LEVEL = "1"
# pip runs this file once per build hook, each in a new process: for the build requirements
# (egg_info), for the metadata (dist_info) and for the wheel. Only a command that builds needs
# the extensions; running mypyc (tens of seconds) for the metadata too tripled its cost.
BUILDS = {"bdist_wheel", "build", "build_ext", "install", "develop", "editable_wheel", "bdist_egg"}
ext_modules = []
if os.environ.get("QUADHIL_PURE", "") not in ("1", "true", "yes") and BUILDS & set(sys.argv[1:]):
    from mypyc.build import mypycify

    # mypy's checks are the compiler's input: a type error stops the build (run `mypy` on the
    # same list to see it); --follow-imports=silent: the uncompiled modules are read for types only
    _say(f"mypyc: type-checking {len(_modules())} modules and translating them to C "
         "(quadhil/compiled.py lists them; QUADHIL_PURE=1 installs without compiling)")
    ext_modules = mypycify(["--ignore-missing-imports", "--follow-imports=silent", *_modules()],
                           opt_level=OPT_LEVEL, debug_level="0", multi_file=True)
    _say("mypyc: C generated")

setup(ext_modules=ext_modules, cmdclass={"build_ext": ParallelBuildExt})
