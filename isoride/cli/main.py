"""The ``isoride`` command line. Every user error is one line on stderr and exit status 2."""
from __future__ import annotations

import argparse
import sys

from ..core.errors import IsorideError
from ..kernels.options import ROUTES

__all__ = ["main"]


def cmd_matrices(args):
    from .commands import load_model
    from ..core.output import dumps

    model = load_model(args)
    mats = model.matrices(route=args.route)
    out = {"model": model.name, "topology": model.topology.name, "dofs": list(model.dofs),
           "parameter_names": list(model.parameter_names),
           "parameters": model.parameter_vector(), **mats._asdict()}
    if args.json:
        sys.stdout.write(dumps(out))
    else:
        import numpy as np

        with np.printoptions(precision=5, linewidth=150, suppress=False):
            print(f"{model.name} ({model.topology.name}); DOFs: {', '.join(model.dofs)}")
            for k, v in mats._asdict().items():
                print(f"\n{k} =\n{v}")


def cmd_derive(args):
    from .derive.build import main as derive_main

    argv = [*args.configs, *(["--check"] if args.check else []), *(["--out", str(args.out)] if args.out else [])]
    return derive_main(argv)


def cmd_check_paper(args):
    try:
        from ..derive import paper
    except ImportError as exc:
        raise IsorideError(f"check-paper needs SymPy ({exc.name} is missing): install isoride[derive]") from None
    from ..core.output import dumps, write_text_atomic

    text = dumps(paper.as_json()) if args.json else paper.report_markdown()
    if args.out:
        write_text_atomic(args.out, text)
    else:
        sys.stdout.write(text)
    return 0


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__

    ap = argparse.ArgumentParser(prog="isoride", description="In-plane ride dynamics of a motorcycle with an isolated powertrain.")
    ap.add_argument("--version", action="version", version=f"isoride {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name, func, help_):
        p = sub.add_parser(name, help=help_, description=help_)
        p.set_defaults(func=func)
        return p

    def with_config(p, rigid=True):
        p.add_argument("config", metavar="CONFIG", help="a config file or a shipped model's name (e.g. kaul2019)")
        if rigid:
            p.add_argument("--rigid", action="store_true", help="use the rigid-mount twin")
        return p

    p = with_config(command("matrices", cmd_matrices, "print M, C, K, Khat, Chat (SI units)"))
    p.add_argument("--json", action="store_true", help="JSON on stdout")
    p.add_argument("--route", choices=ROUTES, default="auto", help="which generated kernel assembles them (C routes: the C kernel)")

    p = command("derive", cmd_derive, "derive topologies and regenerate the kernels (needs SymPy)")
    p.add_argument("configs", nargs="*", metavar="CONFIG")
    p.add_argument("--check", action="store_true", help="write nothing; fail if generated/ differs")
    p.add_argument("--out", default=None, help="output folder")

    p = command("check-paper", cmd_check_paper, "compare the derived EOM with the paper's Eqs. 1-8 (needs SymPy)")
    p.add_argument("--json", action="store_true", help="machine-readable comparison")
    p.add_argument("--markdown", action="store_true", help="the Markdown report (the default)")
    p.add_argument("--out", default=None, help="write to this file instead of stdout")

    from . import commands

    commands.register(command, with_config)
    return ap


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        rc = args.func(args)
    except IsorideError as exc:
        print(f"isoride: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
