"""Argument types of the command line: a bad value is refused while parsing, in one line; options
that the others given would leave without effect are refused before the command runs."""
from __future__ import annotations

import argparse
import math
import sys

from ..core.errors import InputError, IsorideError
from ..core.output import OutputError, check_apart, check_file_target

__all__ = ["Parser", "emit", "finite", "positive", "quantity", "speed_value", "positive_int", "nonnegative_int", "output_file",
           "output_folder", "refuse_conflicts", "refuse_collisions", "INPUT_FILES", "IN_PLACE",
           "DEFAULT_ROAD",
           "DEFAULT_WAVINESS", "DEFAULT_SEED"]

DEFAULT_ROAD = "A"          # --road without --gd
DEFAULT_WAVINESS = 2.0      # --waviness of a custom road (--gd)
DEFAULT_SEED = 0            # --seed of a random road (--random) and of calibrate's random starts


# Every argument that names a file a command reads, by its dest, and the kind of shipped file
# a bare name means (isoride.core.config.SHIPPED). Outputs are the arguments of type
# output_file or output_folder.
INPUT_FILES = {"config": "model", "configs": "model", "study": "study", "targets": "targets",
               "rigid_twin": "model"}

# The outputs that update an input of their command in place, by (command, output's dest): the
# dest of the input each may be. calibrate refits configs: its --out may be CONFIG itself, and
# --rigid-twin is read and rewritten. Any other output on an input's file is refused.
IN_PLACE = {("calibrate", "out"): "config", ("calibrate", "rigid_twin"): "rigid_twin"}


GIVEN = "_options_given"     # the namespace's record of the options given, while parsing


class _StoreOnce(argparse._StoreAction):
    """argparse's plain ``store``, refusing an option given twice (argparse keeps the last one
    silently: ``--case kerb --case hole`` ran the pothole alone)."""

    def __call__(self, parser, namespace, values, option_string=None):
        given = getattr(namespace, GIVEN, None)
        if given is None:
            given = {}
            setattr(namespace, GIVEN, given)
        if option_string is not None and self.dest in given:
            hint = "; combine load cases with commas (--case kerb,hole)" if self.dest == "case" else ""
            both = (f" ({given[self.dest]!r}, then {values!r})"
                    if isinstance(values, str) and isinstance(given[self.dest], str) else "")
            raise argparse.ArgumentError(self, f"given twice{both}: give it once{hint}")
        given[self.dest] = values
        super().__call__(parser, namespace, values, option_string)


class Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line on stderr (exit status 2); it keeps
    its arguments (``arguments``) and subcommands (``commands``) for the checks below, and refuses
    an option given twice."""

    def __init__(self, *args, **kwargs):
        self.arguments, self.commands = [], None
        super().__init__(*args, **kwargs)
        self.register("action", None, _StoreOnce)
        self.register("action", "store", _StoreOnce)

    def parse_args(self, args=None, namespace=None):
        parsed = super().parse_args(args, namespace)
        if hasattr(parsed, GIVEN):
            delattr(parsed, GIVEN)
        return parsed

    def add_argument(self, *args, **kwargs):
        action = super().add_argument(*args, **kwargs)
        self.arguments.append(action)
        return action

    def add_subparsers(self, **kwargs):
        self.commands = super().add_subparsers(**kwargs)
        return self.commands

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def emit(args, result, text, notes=()) -> None:
    """A command's result: --json to stdout, --csv to a file (whole or not at all), each streamed;
    else ``text`` on stdout; then each of ``notes`` on stderr as ``isoride: note: ...``."""
    from ..core.output import write_result

    write_result(result, getattr(args, "csv", None), sys.stdout if args.json else None)
    if not args.json and text is not None:
        print(text)
    for note in notes:
        print(f"isoride: note: {note}", file=sys.stderr)


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None


def finite(text: str) -> float:
    """A finite number (``nan`` and ``inf`` are refused)."""
    value = _number(text)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def positive(text: str) -> float:
    """A finite number above 0."""
    value = _number(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text!r}")
    return value


def quantity(unit: str, plain: str, scale: float = 1.0):
    """An argument type: a bare number, in ``plain`` units (``scale`` ``unit`` each), or a value
    with units (``"72 km/h"``, ``"90 min"``); a positive finite number in ``unit``."""
    from ..core.units import UnitSyntaxError, parse_quantity

    def read(text: str) -> float:
        try:
            value = float(text) * scale
        except ValueError:
            try:
                value = parse_quantity(text, unit)
            except UnitSyntaxError as exc:
                raise argparse.ArgumentTypeError(f"cannot read {text!r} as a value in {plain}: {exc}") from None
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"must be a positive finite value in {plain}, got {text!r}")
        return value
    read.__name__ = plain          # argparse names the type in its messages
    return read


speed_value = quantity("m/s", "m/s")


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None


def positive_int(text: str) -> int:
    """An integer of at least 1."""
    value = _integer(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return value


def positive_int_at_most(limit: int):
    """An argparse type: an integer from 1 to ``limit`` (a count whose cost grows with it)."""
    def check(text: str) -> int:
        value = positive_int(text)
        if value > limit:
            raise argparse.ArgumentTypeError(f"must be at most {limit}, got {text!r}")
        return value
    return check


MAX_STARTS = 1000       # random starts of a fit or a calibration
MAX_WORKERS = 1024      # threads of a local cluster


def nonnegative_int(text: str) -> int:
    """An integer of at least 0."""
    value = _integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}")
    return value


def output_file(text: str) -> str:
    """A file that can be written (not empty, not a folder, in a writable place)."""
    try:
        check_file_target(text)
    except OutputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def output_folder(text: str) -> str:
    """A folder name that is not empty and not an existing file (the writer checks the rest)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an output folder name must not be empty")
    return text


def refuse_conflicts(args) -> None:
    """Refuse an option that another given (or missing) one would leave without effect, then fill
    in the defaults that depend on others: ``--road``, ``--waviness`` and ``--seed`` are parsed
    with ``None`` for "not given". ``args`` is the parsed namespace of any command: each check
    applies where the command has the options it names.

    Raises
    ------
    InputError
        Naming both options.
    """
    if hasattr(args, "gd"):
        if args.gd is not None and args.road is not None:
            raise InputError(f"--road {args.road} (an ISO 8608 class) and --gd (a custom spectrum) both name the "
                             "road: give one")
        if args.gd is None and args.waviness is not None:
            raise InputError("--waviness shapes a custom road spectrum: give --gd with it (an ISO 8608 class's "
                             "waviness is 2)")
        args.road = DEFAULT_ROAD if args.road is None else args.road
        args.waviness = DEFAULT_WAVINESS if args.waviness is None else args.waviness
    if hasattr(args, "random"):
        if args.random is None and args.seed is not None:
            raise InputError("--seed draws a random road: give --random CLASS with it (the sinusoidal road "
                             "has no randomness)")
        args.seed = DEFAULT_SEED if args.seed is None else args.seed
    if hasattr(args, "starts"):
        if args.starts == 1 and args.seed is not None:
            raise InputError("--seed draws the random starts, but --starts 1 is the config's values alone: "
                             "give --starts 2 or more")
        args.seed = DEFAULT_SEED if args.seed is None else args.seed
    if getattr(args, "workers", None) is not None and hasattr(args, "scheduler"):
        from ..studies.distributed import SCHEDULER_ENV, resolve_scheduler

        address = resolve_scheduler(args.scheduler)
        if address is not None:
            given = "--scheduler" if args.scheduler is not None else f"${SCHEDULER_ENV}"
            raise InputError(f"--workers sets the threads of a local cluster, but {given} names the cluster "
                             f"at {address}, whose workers have threads of their own: drop one")


def _label(action) -> str:
    return action.option_strings[-1] if action.option_strings else action.metavar or action.dest.upper()


def refuse_collisions(args, parser: Parser) -> None:
    """Refuse a command whose outputs would overwrite a file it reads, or each other, before it
    runs: every ``output_file`` and ``output_folder`` argument against every :data:`INPUT_FILES`
    one (a shipped file's name resolved to its file), hard and symbolic links included, except
    the pairs of :data:`IN_PLACE`; an output folder may not hold an input either.

    Raises
    ------
    OutputError
        Naming the output and the input.
    """
    from ..core.config import files_read, resolve_path

    command = parser.commands.choices.get(getattr(args, "command", None)) if parser.commands else None
    if command is None:
        return
    inputs, outputs = [], []
    labels = {action.dest: _label(action) for action in command.arguments}
    in_place = {(labels[out], labels[inp]) for (name, out), inp in IN_PLACE.items()
                if name == args.command and out in labels and inp in labels}
    for action in command.arguments:
        value = getattr(args, action.dest, None)
        values = value if isinstance(value, list) else [value]
        values = [v for v in values if isinstance(v, str) and v.strip()]
        if action.type in (output_file, output_folder):
            outputs += [(_label(action), v, action.type is output_folder) for v in values]
        if action.dest in INPUT_FILES:
            for v in values:
                try:
                    path = resolve_path(v, INPUT_FILES[action.dest])
                except IsorideError:          # the command itself says what is wrong with it
                    continue
                inputs.append((_label(action), path))
                if INPUT_FILES[action.dest] == "model":       # its base configs and the files they name
                    inputs += files_read(path)
    check_apart(inputs, outputs, in_place)
