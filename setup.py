"""Build: the package as plain Python, plus the emulation's hot modules compiled with mypyc.

The module list is quadhil/compiled.py (read here as a file, not imported). QUADHIL_PURE=1
builds without compiling (every module runs as Python, slower: docs/speed.md).
The C compilation runs on every core (QUADHIL_BUILD_JOBS=N to choose): mypyc puts all the
modules' code into one extension of ~50 C files, which setuptools alone compiles one by one, and
all again at every build (ParallelBuildExt keeps the unchanged ones)."""

import ast
import hashlib
import os
import sys
import sysconfig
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
_said = []


def _say(msg: str) -> None:
    """A progress line the user sees. pip hides a build backend's output (all of it shows with
    `pip install -v`), and a first install compiles for a minute: the line goes to the terminal
    when there is one, else to stderr (pip's log). The first starts a line of its own: pip's
    "Building wheel for quadhil ... " waits on the terminal for its "done"."""
    line = f"quadhil build [{time.monotonic() - T0:5.1f} s]: {msg}\n"
    try:
        with open("/dev/tty", "w") as tty:
            tty.write(line if _said else "\n" + line)
    except OSError:
        sys.stderr.write(line)
    _said.append(msg)


def _jobs(parallel) -> int:
    env = os.environ.get("QUADHIL_BUILD_JOBS", "")
    if env.isdigit() and int(env) > 0:
        return int(env)
    if isinstance(parallel, int) and not isinstance(parallel, bool) and parallel > 0:
        return parallel
    return os.cpu_count() or 1


def _headers_digest(src_dir: str, include_dirs) -> str:
    """One digest of every C header an object may include beyond Python's own: mypyc's generated
    headers (beside the sources) and its runtime's (an include directory, with subdirectories)."""
    h = hashlib.sha256()
    files = [(src_dir, f) for f in sorted(Path(src_dir).glob("*.h"))]
    for d in sorted({os.path.abspath(d) for d in include_dirs if d and os.path.isdir(d)} - SYSTEM_INCLUDES):
        files += [(d, f) for f in sorted(Path(d).rglob("*.h"))]    # Python's: sys.version in the key
    for d, f in files:
        h.update(f.relative_to(d).as_posix().encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


SYSTEM_INCLUDES = {os.path.abspath(sysconfig.get_paths()[k]) for k in ("include", "platinclude")}


class ParallelBuildExt(build_ext):
    """build_ext that compiles the C files of one extension in parallel (the compiler is a
    subprocess per file, so threads suffice), then the one-file extensions in parallel; an object
    whose source, headers and compiler command are those of its last compilation is kept (the
    key beside it, NAME.o.key): a second `pip install` of a checkout, whose build/ keeps the
    objects, compiles only the C that changed. setuptools would compile all again, as the
    isolated build environment's mypyc headers are new files each time."""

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
        compile_one = self.compiler.compile
        digests: dict = {}

        def key_of(src, kwargs) -> tuple[str, str]:
            """(object path, key): the key of the source, its headers and the compiler command."""
            obj = self.compiler.object_filenames([src], strip_dir=0, output_dir=kwargs.get("output_dir"))[0]
            dirs = (os.path.dirname(src), *(kwargs.get("include_dirs") or ()), *self.compiler.include_dirs)
            if dirs not in digests:
                digests[dirs] = _headers_digest(dirs[0], dirs[1:])
            # no paths: pip's isolated build environment, where mypyc's headers are, is a new
            # temporary directory each time (the headers' contents are in the digest)
            command = (self.compiler.compiler_so, kwargs.get("macros"), kwargs.get("extra_preargs"),
                       kwargs.get("extra_postargs"), sys.version)
            return obj, hashlib.sha256(repr(command).encode() + Path(src).read_bytes()
                                       + digests[dirs].encode()).hexdigest()

        def kept(obj: str, key: str) -> bool:
            stamp = Path(obj + ".key")
            return os.path.exists(obj) and stamp.is_file() and stamp.read_text() == key

        def compile_keyed(src, obj, key, kwargs):
            Path(obj + ".key").unlink(missing_ok=True)
            objs = compile_one([src], **kwargs)
            Path(obj + ".key").write_text(key)
            return objs

        def compile_many(sources, *args, **kwargs):
            if args:                  # setuptools passes all but the sources by keyword
                return compile_one(sources, *args, **kwargs)
            keys = [key_of(src, kwargs) for src in sources]
            todo = [i for i, (obj, key) in enumerate(keys) if not kept(obj, key)]
            if len(sources) > 1:
                same = len(sources) - len(todo)
                _say(f"compiling {len(todo)} of {len(sources)} C files on {jobs} core(s)"
                     + (f" ({same} unchanged since the last build: kept)" if same else " (the largest first)"))
            todo.sort(key=lambda i: -os.path.getsize(sources[i]))      # the largest first
            last = time.monotonic()
            with ThreadPoolExecutor(max_workers=jobs) as pool:
                futures = [pool.submit(compile_keyed, sources[i], *keys[i], kwargs) for i in todo]
                for k, fut in enumerate(as_completed(futures), start=1):
                    fut.result()
                    # a line per sixth of the files, and at least one in 10 s (the largest go
                    # first, each ~5 s of a compiler on a loaded machine)
                    if len(sources) > 1 and (k % max(1, len(todo) // 6) == 0 or k == len(todo)
                                             or time.monotonic() - last > 10):
                        _say(f"  {k}/{len(todo)} C files compiled")
                        last = time.monotonic()
            return [obj for obj, _ in keys]   # the order asked for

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


# -O1 rather than mypyc's default -O3: the C compiles in ~40 % less compiler time than at -O2 (the
# compiler is half of a first install's CPU time), and the emulation runs ~3 % slower than at -O2
# (docs/speed.md, "What the install compiles"); -g0: no debug info to write
OPT_LEVEL = "1"
# pip runs this file once per build hook, each in a new process: for the build requirements
# (egg_info), for the metadata (dist_info) and for the wheel. Only a command that builds needs
# the extensions; running mypyc (tens of seconds) for the metadata too tripled its cost.
BUILDS = {"bdist_wheel", "build", "build_ext", "install", "develop", "editable_wheel", "bdist_egg"}


def _extensions() -> list:
    if os.environ.get("QUADHIL_PURE", "") in ("1", "true", "yes") or not BUILDS & set(sys.argv[1:]):
        return []
    from mypyc.build import mypycify

    # mypy's checks are the compiler's input: a type error stops the build (run `mypy` on the
    # same list to see it); --follow-imports=silent: the uncompiled modules are read for types only
    _say(f"mypyc: type-checking {len(_modules())} modules and translating them to C "
         "(quadhil/compiled.py lists them; QUADHIL_PURE=1 installs without compiling)")
    ext_modules = mypycify(["--ignore-missing-imports", "--follow-imports=silent", *_modules()],
                           opt_level=OPT_LEVEL, debug_level="0", multi_file=True)
    _say("mypyc: C generated")
    return ext_modules


# pip's backend (setuptools.build_meta) runs this file as __main__, as `python setup.py` does;
# imported (tests/quadhil/test_compiled_build.py), it only defines ParallelBuildExt
if __name__ == "__main__":
    setup(ext_modules=_extensions(), cmdclass={"build_ext": ParallelBuildExt})
