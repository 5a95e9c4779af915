"""`isoride event`: the response in time to a large load (a bump, a pothole, a road profile, a
launch, a torque reversal, a run-down or run-up) with the config's snubbers, bump stops and tyre
lift-off: each mount's deflection envelope against its clearance, and the peak forces."""
from __future__ import annotations

import argparse

from ..core.contacts import CASE_FIELDS, CASE_KINDS, load_cases_of, read_case_fields
from ..core.errors import InputError
from .options import emit

__all__ = ["register", "cases_from_args"]

# The command-line option of each load-case field (its dest is the field's name).
OPTIONS = {"height": "--height", "depth": "--depth", "length": "--length", "speed": "--speed", "start": "--start",
           "torque": "--torque", "drive": "--drive", "overrun": "--overrun", "ramp": "--ramp", "time": "--time",
           "rpm": "--rpm", "file": "--profile"}


def _case_names(text) -> list:
    """The names and kinds ``--case`` gives, comma-separated."""
    return [c.strip() for c in (text or "").split(",")]


def cases_from_args(model, args):
    """The load case of ``--case`` (kinds and config case names, comma-separated) and the field
    options; an option no case uses is refused."""
    from ..analysis.events import Combined, case_from_fields, load_case
    from ..analysis.events.cases import added_twice

    names = _case_names(args.case)
    if not names or not all(names):
        raise InputError(f"--case must name load cases: kinds ({', '.join(CASE_KINDS)}) or the config's "
                         f"[load_cases], comma-separated; got {args.case!r}")
    given = {f: getattr(args, f) for f in OPTIONS if getattr(args, f) is not None}
    named = load_cases_of(model.config)
    twice = added_twice(named, names)
    if twice:
        raise InputError(f"--case {args.case} adds {', '.join(map(repr, twice))} twice: a combination takes each "
                         "case once (the options give one case of each kind)")
    if {"rundown", "runup"} <= set(names):
        raise InputError(f"--case {args.case}: a run-down and a run-up given here share one --start, --time and "
                         "--rpm, so they would turn the engine at once; write the pair in the config's "
                         "[load_cases] (one may start once the other has ended: docs/events.md) and name it")
    used, cases = set(), []
    for name in names:
        if name in CASE_KINDS:
            fields = {f: v for f, v in given.items() if f in CASE_KINDS[name]}
            used |= set(fields)

            def fail(field, problem, kind=name):
                option = OPTIONS[field]
                raise InputError(f"{kind}: {option} {problem}" if not problem.startswith("missing")
                                 else f"a {kind} needs {option} ({problem[len('missing ('):-1]})")
            values = read_case_fields(name, fields, fail)
            cases.append(case_from_fields(name, values))
        elif name in named:
            cases.append(load_case(model, name))
        else:
            raise InputError(f"unknown load case {name!r}: a kind ({', '.join(CASE_KINDS)}) or a name of the "
                             f"config's [load_cases] ({', '.join(named) or 'none'})")
    unused = [OPTIONS[f] for f in given if f not in used]
    if unused:
        kinds = ", ".join(n for n in names if n in CASE_KINDS) or "only the config's cases, whose fields it gives"
        raise InputError(f"{', '.join(unused)} {'has' if len(unused) == 1 else 'have'} no effect on "
                         f"--case {args.case} ({kinds}): drop {'it' if len(unused) == 1 else 'them'}")
    return cases[0] if len(cases) == 1 else Combined(tuple(cases))


def _seconds(text):
    from ..core.units import UnitSyntaxError, parse_quantity

    try:
        value = float(text)
    except ValueError:
        try:
            value = parse_quantity(text, "s")
        except UnitSyntaxError as exc:
            raise argparse.ArgumentTypeError(f"cannot read {text!r} as a time in s: {exc}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive time, got {text!r}")
    return value


_seconds.__name__ = "time"


def cmd_event(args):
    from ..analysis.events.prepare import DURATION_RANGE, MIN_DT
    from ..core.limits import check_number
    from ..core.output import check_apart
    from .commands import load_model

    model = load_model(args)
    case = cases_from_args(model, args)
    profiles = [("the road profile", c.source) for c in case.parts() if getattr(c, "source", "")]
    check_apart(profiles, [("--csv", args.csv, False)])
    if args.dt is not None:
        check_number(args.dt, "--dt", MIN_DT, 1.0, "s")
    if args.duration is not None:
        check_number(args.duration, "--duration", *DURATION_RANGE, "s")
    names, named = _case_names(args.case), load_cases_of(model.config)
    if all(n in named for n in names):                # the config's own: refusals name their keys
        case = names[0] if len(names) == 1 else names
    r = model.event(case, duration=args.duration, dt=args.dt)
    emit(args, r, None if args.json else r.table(), r.notes() if args.json else ())    # (both hold the notes)


def register(command, with_config):
    from .options import output_file

    p = with_config(command("event", cmd_event, "response in time to a large load (bump, pothole, road profile, "
                                                "launch, torque reversal, run-down, run-up) with snubbers, bump stops "
                                                "and tyre lift-off"))
    p.add_argument("--case", required=True,
                   help=f"the load case: a kind ({', '.join(CASE_KINDS)}) or a name of the config's [load_cases]; "
                        "several, comma-separated, act together (bump,launch)")
    for field, option in OPTIONS.items():
        unit, what, *_, example, default = CASE_FIELDS[field]
        kinds = ", ".join(k for k, fields in CASE_KINDS.items() if field in fields)
        if field == "file":
            text = "a road profile: a CSV file of distance and height (headed with units, e.g. 'x (m)', 'z (mm)')"
        else:
            shown = "the engine's idle" if default == "idle" else f"{default:g} {unit}" if default is not None else None
            text = f"{what} ('{example}'; a bare number is {unit}){f', default {shown}' if shown else ''}"
        p.add_argument(option, dest=field, default=None, metavar="FILE" if field == "file" else "VALUE",
                       help=f"{text}; for {kinds}")
    p.add_argument("--duration", type=_seconds, default=None,
                   help="seconds from rest (default: until the inputs settle, and 1 s more)")
    p.add_argument("--dt", type=_seconds, default=None,
                   help="sample interval (default: a tenth of the highest mode's period, or finer for a short "
                        "input)")
    p.add_argument("--json", action="store_true", help="JSON on stdout")
    p.add_argument("--csv", metavar="FILE", type=output_file, help="every output against time to a CSV file")
