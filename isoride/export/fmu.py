"""FMI 2.0 FMUs of a model: co-simulation (exact first-order-hold step) or model exchange.

The FMU is compiled for this platform with the system's C compiler from the hand-written
source in ``csrc/fmu/`` (the FMI functions and the matrix exponential) and the topology's
generated kernel (``generated/<topology>.c``, for ``<topology>_matrices``). The FMI 2 headers
come from FMPy (the extra ``isoride[fmu]``).

Variables, in value-reference order:

- every model parameter, ``causality="parameter"``, ``variability="tunable"``, with its SI unit,
  description and the config's value as start value;
- inputs ``road_front``, ``road_rear`` (road height under each tyre, m),
  ``road_front_rate``, ``road_rear_rate`` (its vertical velocity, m/s), ``engine_fx``,
  ``engine_fy`` (N) and ``engine_m`` (N*m) at the powertrain CoM;
- outputs: every one of ``model.outputs``: each DOF ``<dof>`` (m or rad), ``<dof>_vel`` and
  ``<dof>_acc``, the isolator forces and deflections, the loads on the frame, the swing-arm and
  tyre loads, the suspension travel and the accelerations of the seat and other named points;
- with Maxwell or hydraulic mounts, each mount state of ``model.state_space()`` (``front_y_branch1``,
  ``rear_y_fluid`` ...), ``causality="local"``, and its rate ``der(<state>)``: in model exchange
  they are continuous states of their own, after q and qd.

A Maxwell or hydraulic mount is exact, as in :func:`isoride.export.statespace.state_space`: its
internal states z are in the continuous state [q, qd, z], its force in the isolator and frame
outputs. Its values stay tunable parameters: the C code recomputes the mount's state form, its
axis (the deflection output's row) and the outputs its force moves from the parameters. Its
model and number of branches are fixed when the FMU is built; the axis' damping parameter has no
effect (the mount replaces it; its description says so). A fractional or table mount has no
finite set of internal states: the FMU refuses it, naming a Maxwell model as what it takes.

Co-simulation integrates each communication step exactly for inputs linear over the step
(see ``csrc/fmu/isoride_fmu.c``): the road height moves with the rate input over the step (or
with its input derivative, when the master sets one; ``canInterpolateInputs``), every other
input is held (or follows its input derivative). A master that feeds each height with the slope to the
next sample as its rate reproduces :func:`isoride.analysis.timeresp.time_response`.
"""
from __future__ import annotations

import hashlib
import io
import re
import uuid
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from ..core.errors import InputError, IsorideError
from .statespace import signals

__all__ = ["FMUBuildError", "KINDS", "build_fmu", "model_description", "mount_states", "fmi2_headers",
           "model_identifier"]

KINDS = {"cs": "co-simulation", "me": "model exchange"}
CONFIG_KIND = "isoride FMU config"          # the cache entry of an FMU's configuration header
CONFIG_HEADER = "isoride_fmu_config.h"
MOUNT_CODES = {"maxwell": 1, "hydraulic": 2}     # the mounts with a state form, as the C code names them
HYDRAULIC_ORDER = ("c_r", "A_p", "C1", "C2", "I_i", "R_i")   # a hydraulic mount's parameters, in the C code's order
# SI base-unit exponents of the unit symbols used by the parameter spec and the outputs.
_BASE = {"kg": {"kg": 1}, "m": {"m": 1}, "s": {"s": 1}, "rad": {"rad": 1},
         "N": {"kg": 1, "m": 1, "s": -2}, "Hz": {"s": -1}}


class FMUBuildError(IsorideError):
    """The FMU could not be built (no C compiler, no FMI headers, a failed compile)."""


def _source_dir() -> Path:
    """csrc/fmu/: beside the package in a source tree, inside it once installed."""
    import isoride

    pkg = Path(isoride.__file__).resolve().parent
    for cand in (pkg.parent / "csrc" / "fmu", pkg / "csrc" / "fmu"):
        if (cand / "isoride_fmu.c").is_file():
            return cand
    raise FMUBuildError(f"the FMU's C source (csrc/fmu/isoride_fmu.c) is missing from {pkg}")


def fmi2_headers() -> Path:
    """The folder of FMPy's FMI 2 headers (fmi2Functions.h ...)."""
    try:
        from importlib.resources import files

        folder = Path(str(files("fmpy") / "c-code"))
    except ImportError:
        raise FMUBuildError("building an FMU needs FMPy's FMI 2 headers: pip install 'isoride[fmu]'") from None
    if not (folder / "fmi2Functions.h").is_file():
        raise FMUBuildError(f"FMPy is installed but ships no fmi2Functions.h in {folder}")
    return folder


def model_identifier(name: str) -> str:
    """A C identifier from a model's name (the FMU's library name)."""
    ident = re.sub(r"\W+", "_", name).strip("_") or "isoride"
    return ident if not ident[0].isdigit() else f"m_{ident}"


def _unit_exponents(unit: str) -> dict:
    out: dict = {}
    num, *den = unit.replace("²", "^2").replace("³", "^3").replace("·", "*").split("/")
    for sign, part in [(1, num), *((-1, d) for d in den)]:
        for tok in part.split("*"):
            sym, _, exp = tok.strip().partition("^")
            if sym in ("", "1"):
                continue
            if sym not in _BASE:
                raise FMUBuildError(f"no SI base units known for the unit {unit!r}")
            for base, e in _BASE[sym].items():
                out[base] = out.get(base, 0) + sign * e * int(exp or 1)
    return {k: v for k, v in out.items() if v}


def _signals(model):
    """The FMU's inputs and outputs, checked: the outputs start with q, qd, qdd (the states
    and their derivatives, in DOF order)."""
    ins, outs = signals(model)
    n, names = len(model.dofs), [o.name for o in outs]
    expected = [*model.dofs, *(f"{d}_vel" for d in model.dofs), *(f"{d}_acc" for d in model.dofs)]
    if names[:3 * n] != expected or [s.name for s in model.inputs][:2] != ["road_front", "road_rear"]:
        raise FMUBuildError(f"{model.topology.name}: the kernel's signals are not laid out as the FMU expects")
    return ins, outs


def _refuse_without_state_form(model) -> None:
    """An InputError where a mount of ``model`` has no state form (fractional, table)."""
    bad = [a for a in model.mount_definitions if a.model not in MOUNT_CODES]
    if bad:
        a = bad[0]
        more = f" (and {len(bad) - 1} more axes)" if len(bad) > 1 else ""
        data = a.values["file"] if a.model == "table" else "DATA.csv"
        raise InputError(f"isolator {a.name!r} axis {a.axis} has a {a.model} mount ({a.key}){more}, which the FMU "
                         f"does not take (it has no finite set of internal states): give it a Maxwell mount "
                         f"(model = \"maxwell\"; isoride mount fit {data} --model maxwell fits one)")


def _state_description(axis_name, model, state):
    if model == "maxwell":
        return f"deflection of {state.replace('branch', 'branch ')}'s damper in the {axis_name} Maxwell mount"
    what = {"fluid": "fluid column (equivalent piston displacement)", "fluid_vel": "fluid column's velocity"}[state]
    return f"{what} of the {axis_name} hydraulic mount"


def _rate_unit(unit: str) -> str:
    return f"{unit}²" if unit.endswith("/s") else f"{unit}/s"


def mount_states(model) -> tuple:
    """The mounts' internal states as the FMU holds them: ((name, unit, description), ...) in the
    order of the state vector (those of ``model.state_space()``); none without mounts."""
    if not model.mount_definitions:
        return ()
    _refuse_without_state_form(model)
    names = iter(model.system().internal_states)
    out = []
    for axis in model.mount_axes():
        for state in axis.state_form.states:
            name, unit = next(names)
            out.append((name, unit, _state_description(axis.name, axis.model, state)))
    return tuple(out)


def _mount_layout(model) -> tuple:
    """((model code, stiffness index, damping index, deflection output row, own parameter indices,
    axis name), ...) of the model's mounts, as the C code reads them (see its header comment)."""
    _refuse_without_state_form(model)
    pnames = model.parameter_names
    rows = [o[0] for o in model.kernel.module.OUTPUTS]
    out = []
    for a in model.mount_definitions:
        names = a.parameter_names()
        own = ([n for pair in names["branches"] for n in pair] if a.model == "maxwell"
               else [names[k] for k in HYDRAULIC_ORDER])
        out.append((MOUNT_CODES[a.model], pnames.index(f"iso{a.isolator}_k{a.axis}"),
                    pnames.index(f"iso{a.isolator}_c{a.axis}"), rows.index(f"iso{a.isolator}_d{a.axis}"),
                    tuple(pnames.index(n) for n in own), f"{a.name} {a.axis}"))
    return tuple(out)


def model_description(model, kind: str = "cs", guid: str = "{00000000-0000-0000-0000-000000000000}") -> str:
    """The modelDescription.xml of ``model``'s FMU (FMI 2.0)."""
    from .. import __version__

    if not isinstance(kind, str) or kind not in KINDS:
        raise InputError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    ident = model_identifier(model.name)
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": model.name, "guid": guid,
        "description": f"isoride {model.topology.name}: in-plane ride of a motorcycle, "
                       f"{len(model.dofs)} DOF, road input at both tyres",
        "generationTool": f"isoride {__version__}", "variableNamingConvention": "flat",
        "numberOfEventIndicators": "0"})
    common = {"modelIdentifier": ident, "canBeInstantiatedOnlyOncePerProcess": "false",
              "canNotUseMemoryManagementFunctions": "false", "canGetAndSetFMUstate": "false",
              "canSerializeFMUstate": "false", "providesDirectionalDerivative": "false"}
    if kind == "cs":
        ET.SubElement(root, "CoSimulation", {**common, "needsExecutionTool": "false",
                                             "canHandleVariableCommunicationStepSize": "true",
                                             "canInterpolateInputs": "true", "maxOutputDerivativeOrder": "0",
                                             "canRunAsynchronuously": "false"})
    else:
        ET.SubElement(root, "ModelExchange", {**common, "needsExecutionTool": "false",
                                              "completedIntegratorStepNotNeeded": "true"})
    ins, outs = _signals(model)
    params = model.parameters
    values = model.parameter_vector()
    states = mount_states(model)
    units = sorted({p.unit for p in params} | {s.unit for s in (*ins, *outs)}
                   | {u for _, unit, _ in states for u in (unit, _rate_unit(unit))})
    ud = ET.SubElement(root, "UnitDefinitions")
    for u in units:
        ET.SubElement(ET.SubElement(ud, "Unit", {"name": u}), "BaseUnit",
                      {k: str(v) for k, v in _unit_exponents(u).items()})
    ET.SubElement(ET.SubElement(root, "LogCategories"), "Category", {"name": "logStatusError"})
    ET.SubElement(root, "DefaultExperiment", {"startTime": "0", "stopTime": "3", "stepSize": "0.0005"})
    mv = ET.SubElement(root, "ModelVariables")

    def var(name, vr, causality, variability, description, real, initial=None):
        attrs = {"name": name, "valueReference": str(vr), "description": description,
                 "causality": causality, "variability": variability}
        if initial:
            attrs["initial"] = initial
        ET.SubElement(ET.SubElement(mv, "ScalarVariable", attrs), "Real", real)

    from ..analysis.mounts import unused_parameters

    unused = unused_parameters(model)
    vr = 0
    for p, v in zip(params, values):
        text = f"{p.description} (no effect: {unused[p.name]})" if p.name in unused else p.description
        lo, hi = parameter_range(p)
        var(p.name, vr, "parameter", "tunable", text, {"unit": p.unit, "start": repr(float(v)), "min": repr(lo),
                                                       "max": repr(hi)})
        vr += 1
    for sig in ins:
        var(sig.name, vr, "input", "continuous", sig.description, {"unit": sig.unit, "start": "0.0"})
        vr += 1
    n = len(model.dofs)
    first_out = vr + 1                       # 1-based index of the first output
    for k, (name, unit, text) in enumerate(outs):
        real = {"unit": unit}
        if kind == "me" and k >= n:          # der(q) = qd, der(qd) = qdd
            real["derivative"] = str(first_out + k - n)
        if k < 2 * n:                        # the states: at rest at the start
            real["start"] = "0.0"
            var(name, vr, "output", "continuous", text, real, initial="exact")
        else:
            var(name, vr, "output", "continuous", text, real)
        vr += 1
    first_state = vr + 1                     # 1-based index of the first mount state
    for name, unit, text in states:          # the mounts' states: at rest at the start
        var(name, vr, "local", "continuous", text, {"unit": unit, "start": "0.0"}, initial="exact")
        vr += 1
    for k, (name, unit, text) in enumerate(states):
        real = {"unit": _rate_unit(unit)}
        if kind == "me":
            real["derivative"] = str(first_state + k)
        var(f"der({name})", vr, "local", "continuous", f"rate of the {text}", real)
        vr += 1
    taken = [v.get("name") for v in mv]
    twice = sorted({t for t in taken if taken.count(t) > 1})
    if twice:
        raise FMUBuildError(f"{model.name}: the mount state {twice[0]!r} has the name of another variable")
    first_rate = first_state + len(states)
    ms = ET.SubElement(root, "ModelStructure")
    out_list = ET.SubElement(ms, "Outputs")
    for k in range(len(outs)):
        ET.SubElement(out_list, "Unknown", {"index": str(first_out + k)})
    if kind == "me":
        ders = ET.SubElement(ms, "Derivatives")
        for k in range(n, 3 * n):
            ET.SubElement(ders, "Unknown", {"index": str(first_out + k)})
        for k in range(len(states)):
            ET.SubElement(ders, "Unknown", {"index": str(first_rate + k)})
    init = ET.SubElement(ms, "InitialUnknowns")
    for k in range(2 * n, len(outs)):
        ET.SubElement(init, "Unknown", {"index": str(first_out + k)})
    if kind == "me":                         # the mount states' rates, calculated
        for k in range(len(states)):
            ET.SubElement(init, "Unknown", {"index": str(first_rate + k)})
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _c_string(text: str) -> str:
    """A C string literal of ``text``: printable ASCII as is, every other byte (and the quote,
    the backslash and ?, which could start a trigraph) escaped."""
    out = []
    for b in text.encode("utf-8"):
        ch = chr(b)
        out.append(f"\\{b:03o}" if b < 0x20 or b > 0x7e or ch in '"\\?' else ch)
    return '"' + "".join(out) + '"'


def _c_array(ctype: str, name: str, size: str, items) -> str:
    return f"static const {ctype} {name}[{size}] = {{{', '.join(items)}}};\n"


def _mount_tables(model) -> str:
    """The mounts' part of the configuration header (see csrc/fmu/isoride_fmu.c); a dummy last
    entry keeps every array non-empty."""
    layout = _mount_layout(model)
    nz = [len(own) // 2 if code == MOUNT_CODES["maxwell"] else 2 for code, _, _, _, own, _ in layout]
    first = [sum(len(m[4]) for m in layout[:j]) for j in range(len(layout))]
    own = [i for m in layout for i in m[4]]
    ints = lambda xs: [str(int(x)) for x in [*xs, 0]]    # noqa: E731
    return (f"#define ISO_NMOUNT {len(layout)}\n"
            f"#define ISO_NZ {sum(nz)}\n"
            + _c_array("int", "iso_mount_model", "ISO_NMOUNT + 1", ints(m[0] for m in layout))
            + _c_array("int", "iso_mount_k", "ISO_NMOUNT + 1", ints(m[1] for m in layout))
            + _c_array("int", "iso_mount_c", "ISO_NMOUNT + 1", ints(m[2] for m in layout))
            + _c_array("int", "iso_mount_row", "ISO_NMOUNT + 1", ints(m[3] for m in layout))
            + _c_array("int", "iso_mount_nz", "ISO_NMOUNT + 1", ints(nz))
            + _c_array("int", "iso_mount_first", "ISO_NMOUNT + 1", ints(first))
            + _c_array("int", "iso_mount_params", f"{len(own)} + 1", ints(own))
            + _c_array("char *const", "iso_mount_names", "ISO_NMOUNT + 1", [*(_c_string(m[5]) for m in layout), '""']))


def _config_header(model, guid: str) -> str:
    from ..core.points import sprung_points

    topo = model.kernel.name
    values = ",\n    ".join(repr(float(v)) for v in model.parameter_vector())
    points = [float(c) for xy in sprung_points(model.config).values() for c in xy]
    names = ",\n    ".join(_c_string(n) for n in model.parameter_names)
    return (f"/* FMU configuration of {model.name}, written by isoride.export.fmu. */\n"
            f"#define ISO_KERNEL_HEADER \"{topo}.h\"\n"
            f"#define ISO_MATRICES {topo}_matrices\n"
            f"#define ISO_LOADS {topo}_loads\n"
            f"#define ISO_OUTPUTS {topo}_outputs\n"
            f"#define ISO_NDOF {len(model.dofs)}\n"
            f"#define ISO_NPARAM {len(model.parameter_names)}\n"
            f"#define ISO_NU {len(model.inputs)}\n"
            f"#define ISO_NKOUT {len(model.kernel.module.OUTPUT_NAMES)}\n"
            f"#define ISO_NPOINTS {len(points) // 2}\n"
            f"#define ISO_GUID \"{guid}\"\n"
            f"static const double iso_start_values[ISO_NPARAM] = {{\n    {values}\n}};\n"
            f"static const double iso_points[2 * ISO_NPOINTS + 1] = {{{', '.join(map(repr, points + [0.0]))}}};\n"
            f"static const char *const iso_param_names[ISO_NPARAM] = {{\n    {names}\n}};\n"
            + _parameter_rules(model)
            + _mount_tables(model))


def _parameter_rules(model) -> str:
    """The parameter spec's rules for the unit to refuse a value with: each parameter's allowed
    interval (:func:`parameter_range`), whether it must be above 0, and the pairs that must be
    ordered (b < p), as C arrays."""
    from ..core.spec import SPEC

    lo, hi = zip(*(parameter_range(par) for par in model.parameters))
    names = list(model.parameter_names)
    pairs = [(names.index(r.small), names.index(r.large)) for r in SPEC.relations
             if r.small in names and r.large in names]
    flat = [str(i) for pair in pairs for i in pair] + ["0"]
    return (f"#define ISO_NORDERED {len(pairs)}\n"
            + _c_array("double", "iso_param_min", "ISO_NPARAM", [repr(float(x)) for x in lo])
            + _c_array("double", "iso_param_max", "ISO_NPARAM", [repr(float(x)) for x in hi])
            + _c_array("int", "iso_param_positive", "ISO_NPARAM", ["1" if par.sign == "positive" else "0"
                                                                   for par in model.parameters])
            + _c_array("int", "iso_param_ordered", "2 * ISO_NORDERED + 1", flat))


def parameter_range(par) -> tuple:
    """(min, max) SI of the values the parameter spec accepts for ``par``: its plausible range
    (of the magnitude where its sign is "any"), within its sign."""
    lo, hi = (float(x) for x in par.limits)
    if par.sign == "any":
        return -hi, hi
    if par.sign == "non-negative":
        return max(lo, 0.0), hi
    return lo, hi


def _kernel_sources(model):
    """The generated kernel's C sources and include folders (as the C kernel is built)."""
    from ..kernels import loader

    kernel = model.kernel
    include = [Path(kernel.source_dir)]
    solver_dir = getattr(loader, "solver_dir", None)     # the hand-written solver's header
    if solver_dir is not None:
        include.insert(0, Path(solver_dir()))
    return [kernel.c_source], include


def build_fmu(model, out, kind: str = "cs") -> Path:
    """Compile ``model`` into an FMI 2.0 FMU at ``out`` (written whole or not at all).

    Parameters
    ----------
    model : Model
    out : path
        The .fmu file to write.
    kind : {"cs", "me"}
        Co-simulation (default) or model exchange.

    Returns
    -------
    Path
        The written FMU. Its library is built without ``-march=native``, so it runs on any CPU
        of this platform.

    Raises
    ------
    FMUBuildError
        No C compiler, no FMI headers (FMPy), or a failed compile.
    InputError
        A name not ending in .fmu, an unknown ``kind``, or a fractional or table mount (no state
        form: the FMU takes Maxwell and hydraulic mounts, exactly).
    """
    from ..core.output import write_bytes_atomic

    if Path(out).suffix.lower() != ".fmu":
        raise InputError(f"{out}: an FMU's file name must end in .fmu, as FMI importers look for it")
    _refuse_without_state_form(model)
    from ..kernels.cache import CacheError, UntrustedCache, cache_subdir, store_entry, valid_entry
    from ..kernels.cbuild import CompilerUnavailable, compile_shared

    if not isinstance(kind, str) or kind not in KINDS:
        raise InputError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    headers = fmi2_headers()
    import fmpy

    src = _source_dir()
    ident = model_identifier(model.name)
    kernel_sources, kernel_include = _kernel_sources(model)
    digest = hashlib.sha256(model_description(model, kind).encode())
    for f in [src / "isoride_fmu.c", src / "expm.c", src / "expm.h", *kernel_sources]:
        digest.update(Path(f).read_bytes())
    guid = "{" + str(uuid.UUID(digest.hexdigest()[:32])) + "}"
    xml = model_description(model, kind, guid)
    header = _config_header(model, guid)
    # A cache entry named by the header's hash, so the compiled library is cached like the
    # kernels'; written and verified by the cache's rules, and compared with the header it
    # must hold before anything is compiled from it.
    try:
        build = cache_subdir("fmu") / hashlib.sha256(header.encode()).hexdigest()[:24]
        if not valid_entry(build, CONFIG_KIND):
            store_entry(build, {CONFIG_HEADER: header}, CONFIG_KIND)
        if (build / CONFIG_HEADER).read_bytes() != header.encode():
            from ..core.output import remove_folder

            remove_folder(build)
            raise FMUBuildError(f"the FMU's configuration header in {build} differs from the model's: "
                                "it was removed; build the FMU again")
    except UntrustedCache:
        raise
    except (CacheError, OSError) as exc:
        raise FMUBuildError(f"cannot build the FMU: {exc}") from None
    try:
        lib = compile_shared([src / "isoride_fmu.c", src / "expm.c", *kernel_sources],
                             [build, src, *kernel_include, headers], f"fmu_{ident}", extra_flags=())
    except CompilerUnavailable as exc:
        first = str(exc).strip().splitlines()
        raise FMUBuildError(f"cannot build the FMU: {first[0] if first else exc}") from None
    binary = lib.read_bytes()
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", xml)
        z.writestr(f"binaries/{fmpy.platform}/{ident}{fmpy.sharedLibraryExtension}", binary)
    return write_bytes_atomic(out, buf.getvalue())
