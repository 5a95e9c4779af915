"""`isoride exposure`: daily vibration exposure at the grips, the pegs and the seat, against the
action and limit values of Directive 2002/44/EC."""
from __future__ import annotations

import math

import numpy as np

from ..analysis.exposure import HAND_WEIGHTING, LEVELS, REFERENCE_HOURS, THRESHOLDS
from ..analysis.roads import ISO8608_CLASSES
from ..core.errors import InputError
from .options import emit, quantity, speed_value

__all__ = ["register", "exposure_table"]

DEFAULT_SPEED = 20.0      # m/s


rpm_value = quantity("rpm", "rpm")
hours_value = quantity("s", "h", 3600.0)       # parsed in s, reported in h


def _fmt_hours(t: float) -> str:
    return "never" if not math.isfinite(t) else f"{t:.3g} h"


def exposure_table(r) -> str:
    """Per point and the seat: the value, A(8), and the hours a day to the action and limit values."""
    rpm = np.atleast_1d(r.rpm)
    ranged = rpm.size > 1
    speeds = f"{rpm[0]:g}-{rpm[-1]:g} rpm ({rpm.size} speeds; the worst)" if ranged else f"{rpm[0]:g} rpm"
    lines = [f"vibration exposure of {r.model} at {speeds}, {r.speed:g} m/s on {r.road}, {r.hours:g} h a day",
             f"  A(8) = a sqrt(T / {REFERENCE_HOURS:g} h); action and limit values of Directive 2002/44/EC: "
             f"hand-arm {THRESHOLDS['hand-arm']['action']:g} and {THRESHOLDS['hand-arm']['limit']:g} m/s², "
             f"whole body {THRESHOLDS['whole-body']['action']:g} and {THRESHOLDS['whole-body']['limit']:g} m/s²"]
    if not r.points:
        lines.append("  (no hand or foot points: add a [points] table, e.g. handlebar = [\"550 mm\", \"450 mm\"])")
    a8, to = r.a8, {lev: r.time_to(lev) for lev in LEVELS}
    width = max([9, *map(len, r.values)])
    for where, a in r.values.items():
        k = int(np.argmax(a)) if ranged else 0
        pick = lambda x: float(np.atleast_1d(x)[k])          # noqa: E731
        what = (f"a_hv ({HAND_WEIGHTING}, ISO 5349-1)" if where != "seat"
                else "a_w (ISO 2631-1 health: max of 1.4 a_wx, a_wz)")
        at = f" at {rpm[k]:g} rpm" if ranged else ""
        text = f"  {where:<{width}}  {what}{at}: {pick(a):.4g} m/s², A(8) {pick(a8[where]):.4g} m/s²"
        for lev in LEVELS:
            t = pick(to[lev][where])
            verdict = "exceeded" if t < r.hours else "not reached"
            text += f"; {lev} value after {_fmt_hours(t)} ({verdict})"
        lines.append(text)
    a_v = float(np.atleast_1d(r.a_v)[int(np.argmax(r.a_w)) if ranged else 0])
    lines.append(f"  seat comfort a_v (ISO 2631-1, factors 1, 1, 0.4 m/rad): {a_v:.4g} m/s²")
    return "\n".join(lines)


def cmd_exposure(args):
    from .commands import load_model

    if args.rpm is not None and args.rpm_range is not None:
        raise InputError("--rpm (one speed) and --rpm-range (a range) both give the engine speed: give one")
    from ..analysis.engine import check_rpm, redline_note
    from ..analysis.exposure import check_hours
    from ..kernels.system import check_speed
    from .engine import parse_rpm

    hours = check_hours(args.hours / 3600.0, "--hours")
    check_speed(args.speed)
    if args.rpm is not None:
        rpm = float(check_rpm(args.rpm, "--rpm")[0])
    model = load_model(args)
    if args.rpm is None:
        try:
            rpm = parse_rpm(args.rpm_range, model.engine)
        except InputError as exc:                  # named as this command's option
            raise InputError(str(exc).replace("--rpm ", "--rpm-range ")) from None
        rpm = float(rpm[0]) if rpm.size == 1 else rpm
    r = model.exposure(rpm, args.speed, road=args.road, hours=hours)
    note = redline_note(rpm, model.engine.redline_rpm)
    emit(args, r, None if args.json else exposure_table(r), [note] if note else ())


def register(command, with_config):
    from .options import output_file

    p = with_config(command("exposure", cmd_exposure, "daily vibration exposure at the grips, pegs and seat "
                                                      "(ISO 5349-1, ISO 2631-1, Directive 2002/44/EC)"))
    p.add_argument("--rpm", type=rpm_value, default=None, metavar="RPM",
                   help="one engine speed: rev/min, or with a unit ('6000 rpm', '100 Hz'; not with --rpm-range)")
    p.add_argument("--rpm-range", default=None, metavar="LO:HI:N",
                   help="engine speeds, rev/min, and the worst of them (default: the [engine] table's idle to "
                        "redline, 201 speeds)")
    p.add_argument("--speed", type=speed_value, default=DEFAULT_SPEED,
                   help=f"road speed: m/s, or with a unit ('72 km/h'; default {DEFAULT_SPEED:g} m/s)")
    p.add_argument("--road", default="A", type=str.upper, choices=tuple(ISO8608_CLASSES),
                   help="ISO 8608 class A-H (default A)")
    p.add_argument("--hours", type=hours_value, default=REFERENCE_HOURS * 3600.0,
                   help=f"daily exposure time: h, or with a unit ('90 min'; default {REFERENCE_HOURS:g} h)")
    p.add_argument("--json", action="store_true", help="JSON on stdout")
    p.add_argument("--csv", metavar="FILE", type=output_file, help="every engine speed to a CSV file")
