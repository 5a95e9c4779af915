"""`isoride engine`: the worst engine-order force on the frame, per mount, isolated beside rigid."""
from __future__ import annotations

import numpy as np

from ..analysis.engine import check_rpm
from ..core.errors import InputError
from ..kernels.system import MAX_POINTS
from .options import emit

__all__ = ["register", "parse_rpm", "engine_summary"]


def parse_rpm(text, engine=None) -> np.ndarray:
    """``LO:HI:N`` (N speeds, linear), or one speed; default idle to redline, 201 speeds."""
    if text is None:
        if engine is None:
            raise InputError("--rpm is needed (LO:HI:N)")
        return np.linspace(engine.idle_rpm, engine.redline_rpm, 201)
    parts = text.split(":")
    try:
        if len(parts) == 1:
            lo, hi, n = float(parts[0]), float(parts[0]), 1
        elif len(parts) == 3:
            lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
            if n < 2 or not lo < hi:
                raise ValueError
        else:
            raise ValueError
    except ValueError:
        raise InputError(f"--rpm must be LO:HI:N with LO < HI and N >= 2, or one speed; got {text!r}") from None
    if n > MAX_POINTS:
        raise InputError(f"--rpm may have at most {MAX_POINTS} speeds, got {n}")
    check_rpm([lo, hi], "--rpm")          # the range before the grid: refused as typed
    return np.linspace(lo, hi, n)


def _worst(r, magnitude):
    """(largest value, its rpm, its order) of an (R, n_orders) array."""
    i, k = np.unravel_index(int(np.nanargmax(magnitude)), magnitude.shape)
    return float(magnitude[i, k]), float(r.rpm[i]), float(r.orders[k])


class EngineSummary:
    """Worst forces of an isolated model and of its rigid-mount twin over an rpm range."""

    def __init__(self, model, rpm):
        self.name, self.rpm = model.name, rpm
        self.own = "isolated" if model.topology.isolated else "rigid mount"   # what the config itself is
        self.isolated = model.engine_response(rpm)             # (the config's own response, by its JSON keys)
        self.rigid = model.rigid().engine_response(rpm) if model.topology.isolated else None
        self.mounts = [(model.config.isolator_names[i - 1] if i <= len(model.config.isolator_names) else f"iso{i}", i)
                       for i in range(1, model.topology.n_isolators + 1)]
        self.rows = [("frame", self.isolated.frame_force, None if self.rigid is None else self.rigid.frame_force)]
        self.rows += [(f"mount {name}", self.isolated.force_magnitude(f"iso{i}_fx", f"iso{i}_fy"), None)
                      for name, i in self.mounts]

    def to_dict(self) -> dict:
        out = {"model": self.name, "rpm": [float(self.rpm[0]), float(self.rpm[-1])], "points": int(self.rpm.size),
               "orders": self.isolated.orders, "worst": []}
        for label, iso, rig in self.rows:
            f, rpm, order = _worst(self.isolated, iso)
            row = {"where": label, "isolated_N": f, "isolated_rpm": rpm, "isolated_order": order}
            if rig is not None:
                f, rpm, order = _worst(self.rigid, rig)
                row.update(rigid_N=f, rigid_rpm=rpm, rigid_order=order)
            out["worst"].append(row)
        t = self.isolated.transmissibility
        out["transmissibility_max"] = float(np.nanmax(t)) if np.any(np.isfinite(t)) else None
        worst = {f"{side}_{k}": u for side in ("isolated", "rigid") for k, u in (("N", "N"), ("rpm", "rev/min"),
                                                                                 ("order", "1"))}
        out["units"] = {"rpm": "rev/min", "orders": "1", "worst": worst,
                        "transmissibility_max": "1"}
        return out

    def csv_rows(self):
        from ..core.units import column

        header = [column("rpm", "rev/min"), column("order", "1"), column("shaking", "N"),
                  column("frame_isolated", "N"), column("frame_rigid", "N"),
                  *[column(f"mount_{name}", "N") for name, _ in self.mounts]]
        rows = []
        shaking = self.isolated.shaking_force
        for i, rpm in enumerate(self.rpm):
            for k, order in enumerate(self.isolated.orders):
                rig = float("nan") if self.rigid is None else self.rigid.frame_force[i, k]
                rows.append([float(rpm), float(order), shaking[i, k], self.isolated.frame_force[i, k], rig,
                             *[m[i, k] for _, m, _ in self.rows[1:]]])
        return header, rows

    def table(self) -> str:
        lines = [f"engine orders {', '.join(f'{o:g}' for o in self.isolated.orders)} of {self.name}, "
                 f"{self.rpm[0]:g}-{self.rpm[-1]:g} rpm ({self.rpm.size} speeds): worst force on the frame",
                 f"  {'':<16} {self.own:>13}{'':<28} {'rigid mount' if self.rigid is not None else '':>16}"]
        for label, iso, rig in self.rows:
            f, rpm, order = _worst(self.isolated, iso)
            text = f"  {label:<16} {f:>12.4g} N at {rpm:>7.0f} rpm, order {order:g}"
            if rig is not None:
                f, rpm, order = _worst(self.rigid, rig)
                text = f"{text:<58}   {f:>12.4g} N at {rpm:>7.0f} rpm, order {order:g}"
            lines.append(text)
        t = self.isolated.transmissibility
        if np.any(np.isfinite(t)):
            lines.append(f"  largest force transmissibility to the frame ({self.own}): {np.nanmax(t):.4g}")
        return "\n".join(lines)


def engine_summary(model, rpm=None) -> EngineSummary:
    return EngineSummary(model, parse_rpm(rpm, model.engine) if not isinstance(rpm, np.ndarray) else rpm)


def cmd_engine(args):
    from ..model import load

    from ..analysis.engine import redline_note

    model = load(args.config)
    s = engine_summary(model, args.rpm)
    note = redline_note(s.rpm, model.engine.redline_rpm)
    emit(args, s, None if args.json else s.table(), [note] if note else ())


def register(command, with_config):
    from .options import output_file

    p = with_config(command("engine", cmd_engine, "worst engine-order force on the frame per mount, "
                                                  "isolated beside rigid mount"), rigid=False)
    p.add_argument("--rpm", default=None, metavar="LO:HI:N",
                   help="engine speeds, rev/min (default: the [engine] table's idle to redline, 201 speeds)")
    p.add_argument("--json", action="store_true", help="JSON on stdout")
    p.add_argument("--csv", metavar="FILE", type=output_file, help="every speed and order to a CSV file")
