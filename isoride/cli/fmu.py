"""``isoride fmu``: export a model as an FMI 2.0 FMU."""
from __future__ import annotations

__all__ = ["register"]


def cmd_fmu(args):
    from ..export.fmu import KINDS, build_fmu, mount_states
    from .commands import load_model

    model = load_model(args)
    path = build_fmu(model, args.out, kind=args.kind)
    import fmpy

    from ..export.statespace import signals

    ins, outs = signals(model)
    states = mount_states(model)
    mounts = (f"; {len(states)} mount states ({', '.join(name for name, _, _ in states)}) beside "
              f"{2 * len(model.dofs)} DOF states" if states else "")
    print(f"wrote {path}: FMI 2.0 {KINDS[args.kind]} of {model.name} ({model.topology.name}) for "
          f"{fmpy.platform}; {len(model.parameter_names)} tunable parameters, {len(ins)} inputs "
          f"({', '.join(s.name for s in ins)}), {len(outs)} outputs{mounts}")


def register(command, with_config):
    from .options import output_file

    p = with_config(command("fmu", cmd_fmu, "export an FMI 2.0 FMU (co-simulation or model exchange)"))
    p.add_argument("--out", required=True, type=output_file, help="the .fmu file to write")
    p.add_argument("--kind", choices=("cs", "me"), default="cs",
                   help="cs: co-simulation, exact step for piecewise-linear road input (default); me: model exchange")
