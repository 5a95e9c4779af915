"""The ``isoride`` command line.

Every failure is one line on stderr: a refused input, a bad config, a missing optional
dependency (naming the extra to install), an unwritable output, a closed pipe: exit status 2.
An interrupt: exit status 130; a termination (SIGTERM, as a job's time limit sends it): 143, the
outputs being written removed as after an interrupt. Anything else is a bug in isoride: one
line naming the error type and asking for a report, exit status 1, so a script can tell "my
input was refused" (2) from "isoride failed" (1). ``isoride --traceback ...`` or
``ISORIDE_DEBUG=1`` shows the full traceback of any failure. Progress of slow first-time work (deriving a new topology) is
shown on stderr, as lines starting ``isoride:``.
"""
from __future__ import annotations

import contextlib
import logging
import os
import signal
import sys
import threading
import time
import traceback
import warnings

from ..core.errors import IsorideError, MissingDependency
from ..kernels.options import ROUTES
from .options import Parser, output_file, output_folder, positive_int, refuse_collisions, refuse_conflicts

__all__ = ["main", "build_parser", "EXTRAS", "PROGRESS_LOGGER"]

# Optional dependencies and the extra that installs each.
EXTRAS = {"matplotlib": "plot", "sympy": "derive"}


def cmd_matrices(args):
    from .commands import load_model
    from ..core.output import dumps
    from ..core.units import matrix_units

    model = load_model(args)
    mats = model.matrices(route=args.route)
    out = {"model": model.name, "topology": model.topology.name, "dofs": list(model.dofs),
           "parameter_names": list(model.parameter_names),
           "parameters": model.parameter_vector(), **mats._asdict(),
           "units": {"parameters": [p.unit for p in model.parameters], **matrix_units(model.dof_units)}}
    if args.json:
        sys.stdout.write(dumps(out))
    else:
        import numpy as np

        with np.printoptions(precision=5, linewidth=150, suppress=False):
            print(f"{model.name} ({model.topology.name}); DOFs: {', '.join(model.dofs)}")
            print("SI units: rows are forces (N) or moments (N·m), columns per m or rad of a DOF "
                  "(M: kg, kg·m, kg·m²; C: N·s/m, N·s, N·m·s/rad; K: N/m, N/rad, N·m/rad); "
                  "Khat, Chat per m and m/s of road under the front and the rear tyre")
            for k, v in mats._asdict().items():
                print(f"\n{k} =\n{v}")


def _derive_toolchain(command: str):
    """``isoride.derive.build``, or a :class:`MissingDependency` naming the extra."""
    try:
        from ..derive import build
    except ImportError as exc:
        if (exc.name or "sympy").split(".")[0] not in EXTRAS:
            raise
        raise MissingDependency(f"{command} needs SymPy, which is not installed: "
                                "pip install 'isoride[derive]'") from None
    return build


def cmd_derive(args):
    build = _derive_toolchain("isoride derive")
    return build.run(args.configs, args.out, check=args.check, jobs=args.jobs)


def cmd_check_paper(args):
    _derive_toolchain("isoride check-paper")
    from ..core.output import dumps, write_text_atomic
    from ..derive import paper

    text = dumps(paper.as_json()) if args.json else paper.report_markdown()
    if args.out:
        write_text_atomic(args.out, text)
    else:
        sys.stdout.write(text)
    return 0


def shipped_files() -> dict:
    """Every file that ships with isoride, by kind (plural): [{name, description, and for a
    model its topology and DOF count}]."""
    from ..core.config import SHIPPED, load_config, read_toml, shipped_dir, shipped_names

    out = {}
    for kind, what in SHIPPED.items():
        rows = []
        for name in shipped_names(kind):
            path = shipped_dir(kind) / f"{name}.toml"
            row = {"name": name}
            if kind == "model":
                top = load_config(path).topology
                row.update(topology=top.name, dofs=len(top.dofs))
            node = read_toml(path)
            for key in what.title:
                node = node.get(key) if isinstance(node, dict) else None
            row["description"] = node if isinstance(node, str) else ""
            rows.append(row)
        out[what.plural] = rows
    return out


def cmd_list(args):
    from ..core.config import SHIPPED
    from ..core.output import dumps

    files = shipped_files()
    if args.json:
        sys.stdout.write(dumps(files))
        return
    lines = ["shipped with isoride, each found by its name wherever a file is asked for:"]
    for what in SHIPPED.values():
        lines.append(f"{what.plural} ({what.argument}):")
        width = max((len(row["topology"]) for row in files[what.plural] if "topology" in row), default=15)
        for row in files[what.plural]:
            model = f"{row['topology']:<{width}} {row['dofs']:>2} DOFs  " if "topology" in row else ""
            lines.append(f"  {row['name']:<20} {model}{row['description']}".rstrip())
    print("\n".join(lines))


def build_parser() -> Parser:
    from .. import __version__

    from ..core.config import SHIPPED, shipped_names

    shipped = "; ".join(f"{what.plural}: {', '.join(shipped_names(kind))}" for kind, what in SHIPPED.items())
    ap = Parser(prog="isoride", description="In-plane ride dynamics of a motorcycle with an isolated powertrain.",
                epilog="A CONFIG, --study or --targets argument is read from its path where that exists, "
                       "else it names a file that ships with isoride, by its name (kaul2019) or by its place "
                       f"in the source tree (models/kaul2019.toml). Shipped: {shipped} (isoride list "
                       "describes them).")
    ap.add_argument("--version", action="version", version=f"isoride {__version__}")
    ap.add_argument("--traceback", action="store_true",
                    help="show the full traceback of a failure (or set ISORIDE_DEBUG=1)")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name, func, help_):
        p = sub.add_parser(name, help=help_, description=help_)
        p.set_defaults(func=func)
        return p

    def with_config(p, rigid=True):
        p.add_argument("config", metavar="CONFIG",
                       help="a config file or a shipped model's name (e.g. kaul2019; isoride list shows them)")
        if rigid:
            p.add_argument("--rigid", action="store_true", help="use the rigid-mount twin")
        return p

    p = command("list", cmd_list, "the models, studies and target sets that ship with isoride")
    p.add_argument("--json", action="store_true", help="JSON on stdout")

    p = with_config(command("matrices", cmd_matrices, "print M, C, K, Khat, Chat (SI units)"))
    p.add_argument("--json", action="store_true", help="JSON on stdout")
    p.add_argument("--route", choices=ROUTES, default="auto", help="which generated kernel assembles them (C routes: the C kernel)")

    p = command("derive", cmd_derive, "derive topologies and regenerate the kernels (needs SymPy)")
    p.add_argument("configs", nargs="*", metavar="CONFIG",
                   help="configs whose topologies (and rigid-mount twins) to derive (default: every shipped model)")
    p.add_argument("--check", action="store_true", help="write nothing; fail if generated/ differs")
    p.add_argument("--out", default=None, type=output_folder,
                   help="output folder (default: the isoride.generated package); "
                   "only a new, empty or earlier derive output is replaced")
    p.add_argument("--jobs", type=positive_int, default=None, help="parallel derivations (default: one per core)")

    p = command("check-paper", cmd_check_paper, "compare the derived EOM with the paper's Eqs. 1-8 (needs SymPy)")
    p.add_argument("--json", action="store_true", help="machine-readable comparison")
    p.add_argument("--out", type=output_file, default=None, help="write to this file instead of stdout (Markdown, or JSON with --json)")

    from . import commands, fmu, optimize

    commands.register(command, with_config)
    fmu.register(command, with_config)
    optimize.register(command, with_config)
    from . import engine; engine.register(command, with_config)  # noqa: E702
    from . import exposure; exposure.register(command, with_config)  # noqa: E702
    from . import robust; robust.register(command, with_config)  # noqa: E702
    from . import event; event.register(command, with_config)  # noqa: E702
    from . import mount; mount.register(command, with_config)  # noqa: E702
    return ap


def _one_line(exc) -> str:
    return " ".join(part.strip() for part in str(exc).splitlines() if part.strip()) or type(exc).__name__


def _fail(message: str, status: int, debug: bool) -> int:
    if debug:
        traceback.print_exc()
    print(f"isoride: {message}", file=sys.stderr)
    return status


def _warning_line(message, category, filename, lineno, line=None):
    return f"isoride: warning: {_one_line(message)}\n"


# The logger whose INFO records are progress for the user (a derivation's steps); the records
# of every other logger keep their usual fate (WARNING and above, by default).
PROGRESS_LOGGER = "isoride.kernels.loader"


def _progress_to_stderr():
    """Show the INFO records of :data:`PROGRESS_LOGGER` on stderr, as ``isoride: ...`` lines;
    returns the function that undoes it."""
    logger = logging.getLogger(PROGRESS_LOGGER)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("isoride: %(message)s"))
    level = logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)

    def undo():
        logger.removeHandler(handler)
        logger.setLevel(level)
    return undo


class _NamedStdout:
    """sys.stdout, whose failed writes name it: "No space left on device (standard output)"
    where the system gives no file name of its own."""

    def __init__(self, stream):
        self._stream = stream

    def _named(self, call, *args):
        try:
            return call(*args)
        except OSError as exc:
            if exc.filename is not None or exc.errno is None:
                raise
            raise type(exc)(exc.errno, exc.strerror, "standard output") from None

    def write(self, text):
        return self._named(self._stream.write, text)

    def flush(self):
        return self._named(self._stream.flush)

    def __getattr__(self, name):
        return getattr(self._stream, name)


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that the outputs being written are removed (as
    KeyboardInterrupt removes them) before the process ends: Python's own default ends it at once,
    leaving a staged file behind."""


@contextlib.contextmanager
def terminations_raised():
    """Within the block, SIGTERM raises :class:`Terminated` in the main thread (elsewhere, or
    where a handler other than the default is set, nothing changes)."""
    if threading.current_thread() is not threading.main_thread() \
            or signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        yield
        return

    def terminate(signum, frame):
        raise Terminated

    signal.signal(signal.SIGTERM, terminate)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


@contextlib.contextmanager
def interrupts_not_swallowed():
    """Within: a Ctrl-C (or a SIGTERM's :class:`Terminated`) that lands in a finaliser or a weak
    reference's callback, where Python prints "Exception ignored in ..." and carries on, is raised
    again a millisecond later where the command runs (a one-shot timer), or as the block ends, so
    the command stops (exit 130, or 143) rather than running to its end. Another's SIGALRM
    handler and timer (a test's time limit) are kept: an alarm that is not this one goes to that
    handler, and its timer runs on afterwards.
    (Where there is no such timer, as on Windows, nothing changes.)"""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "setitimer"):
        yield
        return
    hook, pending = sys.unraisablehook, []
    outer, began = signal.getitimer(signal.ITIMER_REAL), time.monotonic()     # (remaining, interval)

    def interrupt(signum, frame):
        if pending:
            kind = pending[0]
            pending.clear()
            raise kind
        if callable(alarm):
            return alarm(signum, frame)
        return None

    def again(unraisable):
        if isinstance(unraisable.exc_value, (KeyboardInterrupt, Terminated)):
            pending.append(type(unraisable.exc_value))
            signal.setitimer(signal.ITIMER_REAL, 1e-3)
        else:
            hook(unraisable)

    alarm = signal.signal(signal.SIGALRM, interrupt)
    sys.unraisablehook = again
    try:
        yield
    finally:
        sys.unraisablehook = hook
        try:
            if pending:                              # swallowed in the block's last millisecond
                signal.setitimer(signal.ITIMER_REAL, 0)
                kind = pending[0]
                pending.clear()
                raise kind
        finally:
            signal.signal(signal.SIGALRM, alarm)
            if outer[0] > 0:
                signal.setitimer(signal.ITIMER_REAL, max(outer[0] - (time.monotonic() - began), 1e-6), outer[1])


def main(argv=None) -> int:
    """Run the command line; returns the exit status (see the module's docstring)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    debug = args.traceback or os.environ.get("ISORIDE_DEBUG", "").strip() not in ("", "0")
    shown = warnings.formatwarning
    if not debug:
        warnings.formatwarning = _warning_line
        # A local Dask cluster shut down under load may leave a timed-out future behind, which
        # asyncio reports on stderr at exit ("Future exception was never retrieved"): not the
        # command's outcome, and no line of it is the user's to act on.
        logging.getLogger("asyncio").setLevel(logging.CRITICAL)
    quiet = _progress_to_stderr()
    stdout, sys.stdout = sys.stdout, _NamedStdout(sys.stdout)
    try:
        refuse_conflicts(args)
        refuse_collisions(args, parser)
        with terminations_raised(), interrupts_not_swallowed():
            rc = args.func(args)
        sys.stdout.flush()            # a closed pipe shows here, not at exit
    except BrokenPipeError:
        # The reader went away (e.g. `| head -1`): nothing more can be written to stdout.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
        return _fail("error: standard output was closed before all output was written", 2, debug)
    except KeyboardInterrupt:
        return _fail("interrupted", 130, debug)
    except Terminated:
        return _fail("terminated", 143, debug)
    except IsorideError as exc:
        return _fail(f"error: {_one_line(exc)}", 2, debug)
    except ImportError as exc:
        name = (exc.name or "").split(".")[0]
        if name in EXTRAS:
            return _fail(f"error: isoride {args.command} needs {name}, which is not installed: "
                         f"pip install 'isoride[{EXTRAS[name]}]'", 2, debug)
        return _fail(f"internal error: {type(exc).__name__}: {_one_line(exc)}. This is a bug in "
                     "isoride: please report it with the command line (--traceback shows details)", 1, debug)
    except MemoryError:
        return _fail("error: not enough memory for this request: ask for fewer points or parameter sets",
                     2, debug)
    except OSError as exc:            # the system refused something: a file, a device, a limit
        where = f" ({exc.filename})" if exc.filename else ""
        return _fail(f"error: {exc.strerror or _one_line(exc)}{where}", 2, debug)
    except Exception as exc:          # a bug: one line, and where to look
        return _fail(f"internal error: {type(exc).__name__}: {_one_line(exc)}. This is a bug in "
                     "isoride: please report it with the command line (--traceback shows details)", 1, debug)
    finally:
        sys.stdout = stdout
        warnings.formatwarning = shown
        quiet()
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
