"""`quadhil` command line: a thin dispatcher.

Each subcommand lives next to the code it drives and is named here as "module:function"; the
function takes argv (the words after the subcommand) and returns an exit code. Modules are
imported only when their command runs, so `quadhil params` does not pay for pymavlink.
"""

from __future__ import annotations

import importlib
import os
import sys
import threading

from quadbase.errors import InputError

COMMANDS: dict[str, tuple[str, str]] = {
    # name: (module:function, one-line help)
    "params": ("plant.cli:params_main", "print the parameter set and the thesis's derived figures"),
    "simulate": ("plant.cli:simulate_main", "open-loop plant prediction from a CSV of motor codes"),
    "decode": ("hil.decode:decode_main", "decode a raw or timestamped capture (MTData, PC link)"),
    "firmware": ("firmware.cli:firmware_main", "firmware tools: test vectors against the C reference"),
    "run": ("quadhil.run:run_main", "fly a scenario: emulated firmware + devices + plant"),
    "view": ("quadhil.view:view_main", "3D animation and still of a flight directory"),
    "capture": ("hil.capture_cli:capture_main", "record timestamped bytes from real links"),
    "replay": ("hil.replay:replay_main", "feed a capture into the emulated firmware and compare"),
    "hil": ("hil.bench_hil:hil_main", "bench HIL: plant and sensors on the PC, a real board on serial"),
    "board": ("hil.serial_board:board_main", "the emulated firmware exposed as a board on serial endpoints"),
    "diagnose": ("quadhil.diagnose.cli:diagnose_main", "what the simulation gets wrong, its cause, the gain"),
    "campaign": ("quadhil.campaign.cli:campaign_main", "many flights (or logs) in parallel on Dask: robustness studies"),
}


def _usage() -> str:
    lines = ["usage: quadhil COMMAND [ARGS...]", "", "commands:"]
    for name, (_, text) in COMMANDS.items():
        lines.append(f"  {name:<10} {text}")
    lines.append("")
    lines.append("quadhil COMMAND --help (or quadhil help COMMAND) for the arguments of one command")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0 if argv else 2
    if argv[0] == "--version":
        from quadhil import __version__

        print(__version__)
        return 0
    name, rest = argv[0], argv[1:]
    if name == "help":          # `quadhil help` and `quadhil help COMMAND`, as git and pip have them
        if not rest:
            print(_usage())
            return 0
        name, rest = rest[0], ["--help"]
    if name not in COMMANDS:
        print(f"quadhil: error: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    target, _ = COMMANDS[name]
    module_name, func_name = target.split(":")
    try:
        func = getattr(importlib.import_module(module_name), func_name)
        code = func(rest)
    except InputError as exc:
        print(f"quadhil {name}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt as exc:
        print(f"quadhil {name}: interrupted", file=sys.stderr)
        return getattr(exc, "exit_code", 130)     # quadhil.journal.Interrupted: 128 + the signal
    except BrokenPipeError:
        return 0
    except OSError as exc:
        # a file the command was told to read or write that the system refuses (a directory
        # that cannot be made, a path under a file, no permission, a full disk): the user's
        # environment, said in one line, not a bug
        if exc.filename is None:
            return _internal(name, exc)
        what = exc.strerror or type(exc).__name__
        print(f"quadhil {name}: error: {exc.filename}: {what}", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug, not bad input: still one line unless asked for more
        return _internal(name, exc)
    return int(code or 0)


def entry() -> None:
    """The `quadhil` command and `python -m quadhil`: main(), then the process ends. After `quadhil
    run` it ends at once, its output flushed (os._exit): every file is closed by then, its plot
    drawers have answered, and the interpreter's teardown (the flight's objects freed, the
    drawer server's exit waited for) is time the user waits for nothing. Not while another
    thread still runs, and not after any other command."""
    code = main()
    if sys.argv[1:2] == ["run"] and threading.active_count() == 1:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):     # a closed pipe: nothing more to say
                pass
        os._exit(code)
    sys.exit(code)


def _internal(name: str, exc: BaseException) -> int:
    if os.environ.get("QUADHIL_TRACEBACK"):
        raise exc
    print(f"quadhil {name}: internal error: {type(exc).__name__}: {exc} "
          "(set QUADHIL_TRACEBACK=1 for the traceback)", file=sys.stderr)
    return 70


if __name__ == "__main__":
    entry()
