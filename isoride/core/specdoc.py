"""The parameter reference page (docs/parameters.md), rendered from the spec.

``python -m isoride.core.specdoc --out docs/parameters.md`` writes it (``make derive`` does);
``--check`` fails when the file differs from a fresh rendering (``make check-generated``).
"""
from __future__ import annotations

import argparse
import sys
from importlib.resources import files
from pathlib import Path

import jinja2

from .spec import CONFIG_FIELDS, KINDS, SPEC, Spec, mount_parameter_entries
from .topology import Topology

__all__ = ["reference_page", "scatter_text", "main"]


def _num(x: float) -> str:
    return f"{x:.4g}"


def reference_page(spec: Spec = SPEC) -> str:
    """The Markdown text of the parameter reference (deterministic)."""
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(files("isoride.templates"))),
                             undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True,
                             keep_trailing_newline=True, autoescape=False)
    top = Topology("rigid-body", "isolated", 1, spec)
    params = top.parameters
    groups, start = [], 0
    for g in spec.groups:
        n = len(g.entries)
        groups.append({"title": g.title or g.when, "note": g.note, "parameters": params[start:start + n]})
        start += n

    def pair(b):
        return f"{_num(b[0])} to {_num(b[1])}"

    def limits(sign, lim):
        return f"\\|x\\| ≤ {_num(lim[1])}" if sign == "any" else pair(lim)

    def own_ranges(parameters):
        """The parameters whose sign or plausible range is their own, not their kind's: "`p` 0.1 to
        10 m, ..." (empty where there are none)."""
        return ", ".join(f"`{p.name}` {limits(p.sign, p.limits)} {p.unit} ({p.sign})" for p in parameters
                         if p.sign != p.kind.sign or tuple(p.limits) != tuple(p.kind.limits))

    return env.get_template("parameters.md.jinja").render(
        kinds=list(KINDS.values()), groups=groups, relations=spec.relations, fields=CONFIG_FIELDS,
        mounts=mount_parameter_entries(((0, "mount", "fractional", 0), (0, "mount", "hydraulic", 0),
                                        (0, "mount_y", "maxwell", 1))),
        pair=pair, limits=limits, scatter=scatter_text, own_ranges=own_ranges)


def scatter_text(kind) -> str:
    """A kind's default production scatter as written in a ``[scatter]`` table: ``±15 %``, ``±2 mm``."""
    how, three_sigma = kind.scatter
    if how == "relative":
        return f"±{_num(100 * three_sigma)} %"
    unit, size = kind.display
    return f"±{_num(three_sigma / size)} {unit}".rstrip()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m isoride.core.specdoc", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="the Markdown file to write")
    ap.add_argument("--check", action="store_true", help="write nothing; fail if the file is stale")
    args = ap.parse_args(argv)
    text = reference_page()
    if args.check:
        current = args.out.read_text(encoding="utf-8") if args.out.exists() else ""
        if current != text:
            print(f"{args.out} is stale: run `make derive`", file=sys.stderr)
            return 1
        return 0
    from .output import write_text_atomic

    write_text_atomic(args.out, text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
