"""The parser of every command, and main: the exit codes and the signals."""

from __future__ import annotations

import argparse
import signal
import threading

from ..errors import DomainError, ParameterError, SolverError
from . import fmu, identify, simulate, transfer
from .args import RunError, UsageError, _fail, _Parser


def _version() -> str:
    from .. import __version__

    return __version__


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="crane3d",
        description=(
            "Dynamics of a 3D overhead crane: simulate it, optimise its moves, identify it "
            "from a logged run."
        ),
    )
    p.add_argument("--version", action="version", version=f"crane3d {_version()}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for command in (simulate, transfer, identify, fmu):
        command.add_parser(sub)
    return p


class _Stopped(BaseException):
    """SIGTERM or SIGHUP, raised where the program is, so that it unwinds as it does for
    Ctrl-C (KeyboardInterrupt) and the half-written outputs are removed."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def _stop(signum, frame):
    # once: a second signal during the cleanup would cut it short
    for s in _STOP_SIGNALS:
        if signal.getsignal(s) is _stop:
            signal.signal(s, signal.SIG_IGN)
    raise _Stopped(signum)


_STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n))


def main(argv=None) -> int:
    """Runs the CLI on argv (sys.argv[1:] when None) and returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as e:
        return _fail(str(e), 2)
    except SystemExit as e:  # --help and --version
        return e.code if isinstance(e.code, int) else 0
    if not getattr(args, "func", None):
        return _fail(
            "a command is required: simulate, transfer, identify or fmu (see 'crane3d --help')",
            2,
        )
    # handlers can only be set from the main thread (main() may run in another); a signal
    # already ignored (nohup) or handled by an embedding program is left to it
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for s in _STOP_SIGNALS:
            if signal.getsignal(s) is signal.SIG_DFL:
                previous[s] = signal.signal(s, _stop)
    try:
        return args.func(args)
    except _Stopped as e:
        return _fail(f"stopped by {signal.Signals(e.signum).name}", 128 + e.signum)
    except UsageError as e:
        return _fail(str(e), 2)
    except RunError as e:
        return _fail(str(e), 1)
    except (DomainError, SolverError, ParameterError) as e:
        return _fail(str(e), 1)
    except OSError as e:
        return _fail(f"cannot write the output: {e}", 1)
    except MemoryError:
        return _fail("out of memory", 1)
    except KeyboardInterrupt:
        return _fail("interrupted", 130)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
