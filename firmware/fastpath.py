"""Optional fast path for the control law: the bit-exact C reference (firmware/c/controller.c)
built with the system C compiler at first use and called from Python.

Why: the Python controller (firmware/controller.py) mirrors the C statement by statement in
Python ints and costs ~60 us per 10 ms cycle, the largest single item of an emulated cycle;
the C does the same in ~2 us plus the call. The two are held bit-exact by
tests/firmware/test_c_reference.py (100,000 random vectors and the edge cases), and
tests/firmware/test_fastpath.py checks that a whole emulated flight gives identical bytes
either way.

    ctrl = fastpath.make_controller()     # CController when a compiler is there, else Controller

Two ways in, the first that builds and checks out: (1) a CPython extension module (`_qcontrol`:
controller.c plus the glue of c/qc_module.c, built with the Python headers; one call per cycle,
~1 us), (2) a plain shared library through ctypes (controller.c alone; no Python headers
needed; ~3 us per cycle in buffer copies and argument conversion). `load().kind` says which;
QUADHIL_FASTPATH=ctypes skips (1).

Build: `cc -std=c99 -O2 -fPIC -shared` into a user cache dir ($QUADHIL_CACHE_DIR, else
$XDG_CACHE_HOME/quadhil, else ~/.cache/quadhil), named by the sha256 of the sources, the
compiler path, the flags and (for the extension) the Python it is built for, so an edited
source builds afresh and a stale library is never loaded. Never inside the repository. The
library is written to a temporary name and renamed, so parallel test workers do not see half a
file.

Fallback: no compiler, a failed build or check, or QUADHIL_FASTPATH=0 gives the Python
Controller, with the reason in `fastpath.why_not()`. Only the state the firmware and its tools
read between cycles is mirrored in Python attributes (cycle, mode, params); the rest of the C's
qc_state_t lives in C (`py_state()` reads its words).
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib.machinery
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path
from types import ModuleType

from firmware import tunables
from firmware.controller import INPUT_FIELDS, OUTPUT_FIELDS, Controller, ControllerInputs, ControllerOutput

C_DIR = Path(__file__).resolve().parent / "c"
SOURCES = ("controller.c", "controller.h", "qc_tables.h")
EXT_SOURCE = "qc_module.c"
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared")
N_IN = len(INPUT_FIELDS)
N_OUT = len(OUTPUT_FIELDS)
N_PARAMS = len(tunables.defaults())



class Loader:
    """A checked native library, made once on first use by `make()`: `get()` gives it, or None
    when QUADHIL_FASTPATH=0, no compiler, or a failed check; `why_not` says which."""

    def __init__(self, what: str, make) -> None:
        self.what = what
        self.make = make
        self.reset()

    def reset(self) -> None:
        """Forget the outcome: the next get() tries again (tests, a changed environment)."""
        self.lib = None
        self.why_not: str | None = None
        self.tried = False

    def get(self):
        if not self.tried:
            self.tried = True
            if os.environ.get("QUADHIL_FASTPATH", "1") == "0":
                self.why_not = "disabled by QUADHIL_FASTPATH=0"
            else:
                try:
                    self.lib = self.make()
                except (OSError, subprocess.SubprocessError) as exc:
                    self.why_not = f"{self.what} unavailable: {exc}"
        return self.lib


def cache_dir() -> Path:
    """Where built libraries live (never the repository)."""
    d = os.environ.get("QUADHIL_CACHE_DIR")
    if d:
        return Path(d)
    x = os.environ.get("XDG_CACHE_HOME")
    return (Path(x) if x else Path.home() / ".cache") / "quadhil"


# the Python side the C must equal: a change to any of these re-runs the check
PY_SOURCES = ("controller.py", "tunables.py", "fixed.py", "control")
VERIFY_VECTORS = 4000          # cycles of firmware.control.vectors: the edge sequences (~2200), then random ones


def _py_files() -> list[Path]:
    root = Path(__file__).resolve().parent
    out: list[Path] = []
    for name in PY_SOURCES:
        p = root / name
        out.extend(sorted(p.glob("*.py")) if p.is_dir() else [p])
    return out


def compiler() -> str:
    """$CC, else cc, gcc or clang on PATH; OSError when there is none."""
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if not cc:
        raise OSError("no C compiler (cc, gcc or clang) on PATH")
    return cc


def extension_flags() -> tuple[str, ...]:
    """The compiler flags that make a CPython extension module for this interpreter: its
    headers (OSError when they are not installed) and, on macOS, symbols left to the
    interpreter."""
    inc = sysconfig.get_paths()["include"]
    if not (Path(inc) / "Python.h").is_file():
        raise OSError(f"no Python headers (Python.h) in {inc}")
    flags = ["-I" + inc]
    plat = sysconfig.get_paths().get("platinclude")
    if plat and plat != inc:
        flags.append("-I" + plat)
    if sys.platform == "darwin":
        flags += ["-undefined", "dynamic_lookup"]
    return tuple(flags)


def extension_suffix() -> str:
    return sysconfig.get_config_var("EXT_SUFFIX") or ".so"


def load_extension(name: str, path: str | Path) -> ModuleType:
    """The extension module `name` (its PyInit_<name>) from the file at `path`; not entered in
    sys.modules."""
    loader = importlib.machinery.ExtensionFileLoader(name, str(path))
    spec = importlib.util.spec_from_file_location(name, str(path), loader=loader)
    if spec is None:
        raise OSError(f"cannot load {path}")
    try:
        mod = importlib.util.module_from_spec(spec)
        loader.exec_module(mod)
    except ImportError as exc:
        raise OSError(f"{path}: {exc}") from exc
    return mod


def build_verified(stem: str, sources: list[Path], hashed: list[Path], flags: tuple[str, ...],
                   check, *, libs: tuple[str, ...] = (), salt: str = "", suffix: str = ".so") -> Path:
    """A shared library built from `sources` with the system compiler and cached in cache_dir()
    under a key of everything it depends on (`hashed`: the C and the Python it must equal, the
    compiler, the flags, `salt`, `suffix`). `check(path)` returns None when the freshly built
    library equals the Python, else the reason: then it is never used, and the reason is
    remembered so the same sources are not rebuilt. OSError with the reason when there is none
    to use. An extension module passes its interpreter's EXT_SUFFIX as `suffix` (the file must
    end so for the import machinery; the suffix names the interpreter's ABI too)."""
    cc = compiler()
    h = hashlib.sha256()
    for path in hashed:
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    h.update(cc.encode() + b"\0" + " ".join(flags).encode() + b"\0" + salt.encode() + b"\0" + suffix.encode())
    key = h.hexdigest()[:16]
    out_dir = cache_dir()
    lib = out_dir / f"{stem}-{key}{suffix}"
    bad = out_dir / f"{stem}-{key}.mismatch"
    if lib.exists():
        return lib
    if bad.exists():
        raise OSError(bad.read_text().strip())
    out_dir.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=suffix, dir=out_dir)
    os.close(fd)
    try:
        res = subprocess.run([cc, *flags, "-o", tmp, *map(str, sources), *libs],
                             capture_output=True, text=True, timeout=120)
        if res.returncode != 0:
            raise OSError(f"{cc} failed: {res.stderr.strip().splitlines()[-1:] or res.returncode}")
        why = check(tmp)
        if why is not None:
            bad.write_text(why + "\n")
            raise OSError(why)
        os.replace(tmp, lib)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return lib


class CtypesQC:
    """controller.c as a plain shared library, called through ctypes (no Python headers
    needed). The state is a ctypes int32 array."""

    kind = "ctypes"

    def __init__(self, lib: ctypes.CDLL) -> None:
        self.lib = lib
        lib.qc_state_size.restype = ctypes.c_size_t
        lib.qc_init.argtypes = [ctypes.c_void_p]
        lib.qc_reset.argtypes = [ctypes.c_void_p]
        lib.qc_step.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        lib.qc_step.restype = None
        self.words = (lib.qc_state_size() + 3) // 4

    def new_state(self):
        st = (ctypes.c_int32 * self.words)()       # qc_state_t: int32/uint32 fields only
        self.lib.qc_init(st)
        return st

    def reset(self, st) -> None:
        self.lib.qc_reset(st)

    def set_params(self, st, p: list[int]) -> None:
        st[0:N_PARAMS] = p                         # qc_state_t starts with int32_t params[QC_N_PARAMS]

    def stepper(self):
        """step(state, inputs) -> outputs, with its own ctypes buffers."""
        qc_step = self.lib.qc_step
        cin, cout = (ctypes.c_int32 * N_IN)(), (ctypes.c_int32 * N_OUT)()

        def step(st, x: list[int]) -> list[int]:
            cin[:] = x
            qc_step(st, cin, cout)
            out = cout[:]
            out[0] &= 0xFFFFFFFF                   # cycle is a uint32 in the C
            return out

        return step

    def state_words(self, st) -> list[int]:
        return list(st)

    def copy_state(self, st):
        new = (ctypes.c_int32 * len(st))()
        new[:] = st[:]
        return new

    def sizes(self) -> tuple[int, int, int]:
        return _c_sizes()


class ExtensionQC:
    """controller.c as the CPython extension module _qcontrol (c/qc_module.c): one call per
    cycle, no buffer copies in Python. The state is a bytearray (a qc_state_t)."""

    kind = "extension"

    def __init__(self, mod: ModuleType) -> None:
        self.mod = mod
        self.set_params = mod.set_params
        self.reset = mod.reset
        self.words = (mod.state_size() + 3) // 4

    def new_state(self) -> bytearray:
        st = bytearray(self.mod.state_size())
        self.mod.init(st)
        return st

    def stepper(self):
        return self.mod.step

    def state_words(self, st: bytearray) -> list[int]:
        return memoryview(st).cast("i").tolist()

    def copy_state(self, st: bytearray) -> bytearray:
        return bytearray(st)

    def sizes(self) -> tuple[int, int, int]:
        return tuple(self.mod.sizes())


def _check(backend) -> str | None:
    why = verify(backend)
    return None if why is None else f"C reference differs from the Python controller: {why}"


def _hashed() -> list[Path]:
    return [C_DIR / n for n in SOURCES] + _py_files()


def _build_extension() -> ExtensionQC:
    """The verified extension module: the C and the Python disagreeing (one edited without the
    other) means this C is never used."""
    flags = CFLAGS + extension_flags()
    path = build_verified("_qcontrol", [C_DIR / EXT_SOURCE, C_DIR / "controller.c"],
                          _hashed() + [C_DIR / EXT_SOURCE], flags,
                          lambda p: _check(ExtensionQC(load_extension("_qcontrol", p))),
                          salt=f"verify {VERIFY_VECTORS} {sys.version}", suffix=extension_suffix())
    return ExtensionQC(load_extension("_qcontrol", path))


def _build_ctypes() -> CtypesQC:
    path = build_verified("libqc", [C_DIR / "controller.c"], _hashed(), CFLAGS,
                          lambda p: _check(CtypesQC(ctypes.CDLL(str(p)))), salt=f"verify {VERIFY_VECTORS}")
    return CtypesQC(ctypes.CDLL(str(path)))


def extension_or_ctypes(build_extension, build_ctypes):
    """build_extension(), else (no Python headers, a failed build or check, or
    QUADHIL_FASTPATH=ctypes) build_ctypes(); OSError naming both reasons when neither is there.
    The one choice of way in for both checked C libraries (controller, plant)."""
    try:
        if os.environ.get("QUADHIL_FASTPATH") == "ctypes":
            raise OSError("not tried: QUADHIL_FASTPATH=ctypes")
        return build_extension()
    except (OSError, subprocess.SubprocessError) as first:
        try:
            return build_ctypes()
        except (OSError, subprocess.SubprocessError) as second:
            raise OSError(f"{second} (extension module: {first})") from second


def _make():
    return extension_or_ctypes(_build_extension, _build_ctypes)


def _c_sizes() -> tuple[int, int, int]:
    """QC_N_PARAMS, QC_N_IN, QC_N_OUT as the C header declares them."""
    text = (C_DIR / "qc_tables.h").read_text()
    got = {}
    for name in ("QC_N_PARAMS", "QC_N_IN", "QC_N_OUT"):
        m = re.search(rf"#define\s+{name}\s+(\d+)", text)
        got[name] = int(m.group(1)) if m else -1
    return got["QC_N_PARAMS"], got["QC_N_IN"], got["QC_N_OUT"]


def verify(lib, n_vectors: int = VERIFY_VECTORS) -> str | None:
    """Run the Python controller and the C (`lib`: a CtypesQC or an ExtensionQC) side by side
    over firmware.control.vectors sequences (edge cases first); None when every output of
    every cycle is equal, else where they first differ."""
    from firmware.control.vectors import sequences

    sizes = lib.sizes()
    if sizes != (N_PARAMS, N_IN, N_OUT):
        return f"sizes (params, inputs, outputs) C {sizes} vs Python {(N_PARAMS, N_IN, N_OUT)}"
    for s, seq in enumerate(sequences(n_vectors, seed=0)):
        py, c = Controller(), CController(lib)
        for k, (pid, pval, x) in enumerate(seq):
            if pid:
                py.set_param(pid, pval)
                c.set_param(pid, pval)
            a, b = py.step_list(list(x)), c.step_list(list(x))
            if a != b or [type(v) for v in a] != [type(v) for v in b]:
                i = next((j for j in range(min(len(a), len(b))) if a[j] != b[j] or type(a[j]) is not type(b[j])),
                         -1) if len(a) == len(b) else -1
                name = OUTPUT_FIELDS[i] if i >= 0 else "length"
                return f"sequence {s} cycle {k}: {name} Python {a[i] if i >= 0 else len(a)} C {b[i] if i >= 0 else len(b)}"
    return None


LOADER = Loader("C controller", _make)


def load() -> ExtensionQC | CtypesQC | None:
    """The C controller (extension module or ctypes library), built on first use; None (see
    why_not()) when unavailable."""
    return LOADER.get()


def why_not() -> str | None:
    """Why make_controller() gave the Python controller (None when it gave the C one)."""
    LOADER.get()
    return LOADER.why_not


def make_controller() -> Controller:
    """The C controller when it can be built, else the Python one: the same numbers either way."""
    lib = load()
    return CController(lib) if lib is not None else Controller()


class CController(Controller):
    """Controller with the C's qc_step doing the arithmetic. Same API as Controller for what the
    firmware uses: step(inp), step_list(x), set_param(id, raw), params (a list: writes made
    directly to it reach the C at the next step), cycle and mode (read back after each step),
    reset()."""

    def __init__(self, lib: ExtensionQC | CtypesQC | None = None) -> None:
        got = lib if lib is not None else load()
        if got is None:
            raise RuntimeError(why_not() or "C controller unavailable")
        self._lib: ExtensionQC | CtypesQC = got
        self._st = self._lib.new_state()
        self._step = self._lib.stepper()
        self._set_params = self._lib.set_params
        super().__init__()                    # params = defaults, then reset()
        self._synced: list[int] | None = None

    # what is mirrored in Python; the rest of qc_state_t lives only in C
    MIRRORED = ("params", "cycle", "mode", "codes")

    def reset(self) -> None:
        super().reset()                       # the Python attributes at power-on ...
        for name in [k for k in self.__dict__ if not k.startswith("_") and k not in self.MIRRORED]:
            del self.__dict__[name]           # ... but only the mirrored ones stay: no stale copies
        self._lib.reset(self._st)
        self._synced = None

    def __getattr__(self, name: str):
        if name.startswith("_"):
            raise AttributeError(name)
        raise AttributeError(f"CController keeps {name!r} in C (qc_state_t): run with QUADHIL_FASTPATH=0 "
                             "or pass controller=Controller() to read it from Python")

    def _sync_params(self) -> None:
        p = self.params
        self._set_params(self._st, p)
        self._synced = list(p)

    def step(self, inp: ControllerInputs) -> ControllerOutput:
        values = self.step_list(inp.as_list())
        return ControllerOutput((values[3], values[4], values[5], values[6]), values)

    def step_list(self, x: list[int]) -> list[int]:
        if self.params != self._synced:
            self._sync_params()
        out = self._step(self._st, x)
        self.cycle = out[0]
        self.mode = out[1]
        self.codes = out[3:7]
        return out

    def py_state(self) -> dict[str, int | list[int]]:
        """The raw qc_state_t words after params (cycle, mode, latched, pid[4], ...), for
        inspection."""
        return {"words": self._lib.state_words(self._st)[N_PARAMS:self._lib.words]}

    def __deepcopy__(self, memo):
        """Emulation.snapshot(): an independent copy of the C state (a library is not copyable)."""
        new = CController.__new__(CController)
        memo[id(self)] = new
        import copy

        for k, v in self.__dict__.items():
            if k in ("_lib", "_set_params"):
                setattr(new, k, v)
            elif k == "_st":
                new._st = self._lib.copy_state(v)
            elif k == "_step":
                new._step = self._lib.stepper()      # its own buffers (ctypes)
            else:
                setattr(new, k, copy.deepcopy(v, memo))
        return new
