"""Analysis subcommands of the CLI: modal, frf, psd, transfer, time, comfort, compare, sweep, report."""
from __future__ import annotations

import sys

import numpy as np

from ..analysis.frf import DEFAULT_KIND, KINDS
from ..analysis.roads import ISO8608_CLASSES, PAPER_SINUSOID
from ..analysis.timeresp import DEFAULT_DT, DEFAULT_DURATION
from ..analysis.transfer import TRANSFER_ROUTES
from ..core.errors import InputError, MissingDependency
from ..kernels.options import ROUTES
from ..kernels.system import DEFAULT_BAND_HZ, DEFAULT_POINTS
from ..kernels.threads import resolve_threads
from .options import (DEFAULT_ROAD, DEFAULT_SEED, DEFAULT_WAVINESS, MAX_STARTS, MAX_WORKERS, emit, finite,
                      nonnegative_int, output_file, output_folder, positive, positive_int, positive_int_at_most,
                      quantity, speed_value)

__all__ = ["register"]

ROAD_CLASSES = tuple(ISO8608_CLASSES)


def load_model(args):
    """The CONFIG argument's model, or its rigid-mount twin with --rigid."""
    from ..model import load

    model = load(args.config)
    return model.rigid() if getattr(args, "rigid", False) else model


def _name_width(names) -> int:
    """Width of a right-aligned column of DOF names: 6, or the longest name."""
    return max([6, *map(len, names)])


def _grid(args):
    from ..kernels.system import frequency_grid

    return frequency_grid(args.fmin, args.fmax, args.points, log=not args.linear)


class ModalTable:
    """``isoride modal``'s result: the modes, with their decoupling under the key "decoupling"
    (JSON) and its per-mode columns after the modal ones (CSV)."""

    def __init__(self, modes, decoupling):
        self.modes, self.decoupling = modes, decoupling

    def to_dict(self) -> dict:
        return {**self.modes.to_dict(), "decoupling": self.decoupling.to_dict()}

    def csv_rows(self):
        header, rows = self.modes.csv_rows()
        extra_header, extra = self.decoupling.mode_columns()
        return [*header, *extra_header], [[*r, *x] for r, x in zip(rows, extra)]

    def text(self) -> str:
        return f"{self.modes.table()}\n\n{self.decoupling.table()}"


def cmd_modal(args):
    model = load_model(args)
    r = ModalTable(model.modal(), model.decoupling())
    emit(args, r, r.text())


def cmd_frf(args):
    model = load_model(args)
    r = model.frf(_grid(args), kind=args.kind, speed=args.speed)
    inputs = [f"wheelbase-filtered at {args.speed:g} m/s"] if r.filtered else ["front tyre input", "rear tyre input"]
    lines = [f"{args.kind} FRF of {model.name}, {args.fmin:g}-{args.fmax:g} Hz: peak |FRF| and its frequency"]
    mag = np.abs(r.values).reshape(r.f_hz.size, len(model.dofs), -1)
    w = _name_width(model.dofs)
    for j, label in enumerate(inputs):
        lines.append(f"  {label}:")
        for i, d in enumerate(model.dofs):
            k = int(np.argmax(mag[:, i, j]))
            lines.append(f"    {d:>{w}}: {mag[k, i, j]:10.4g} {r.unit(i):<10} at {r.f_hz[k]:8.3f} Hz")
    emit(args, r, "\n".join(lines))


class TransferTable:
    """``isoride transfer``'s result: H (N, n_out, n_in) with its grid, names and units."""

    def __init__(self, f_hz, values, outputs, inputs):
        self.f_hz, self.values, self.outputs, self.inputs = f_hz, values, outputs, inputs

    def unit(self, o, i) -> str:
        from ..core.units import ratio_unit

        return ratio_unit(self.outputs[o].unit, self.inputs[i].unit)

    def pairs(self):
        return [(o, i) for o in range(len(self.outputs)) for i in range(len(self.inputs))]

    def to_dict(self) -> dict:
        return {"f_hz": self.f_hz, "outputs": [s.name for s in self.outputs], "inputs": [s.name for s in self.inputs],
                "magnitude": np.abs(self.values), "phase_rad": np.angle(self.values),
                "units": {"f_hz": "Hz", "phase_rad": "rad",
                          "magnitude": [[self.unit(o, i) for i in range(len(self.inputs))]
                                        for o in range(len(self.outputs))]}}

    def csv_rows(self):
        from ..core.units import column

        names = [f"{self.outputs[o].name}/{self.inputs[i].name}" for o, i in self.pairs()]
        header = [column("f", "Hz"), *[column(f"{n} |H|", self.unit(o, i)) for n, (o, i) in zip(names, self.pairs())],
                  *[column(f"{n} phase", "rad") for n in names]]
        mag = np.abs(self.values).reshape(self.f_hz.size, -1)
        phase = np.angle(self.values).reshape(self.f_hz.size, -1)
        return header, [[f, *m, *ph] for f, m, ph in zip(self.f_hz, mag, phase)]

    def text(self, title) -> str:
        lines = [title]
        for o, i in self.pairs():
            mag = np.abs(self.values[:, o, i])
            k = int(np.argmax(mag))
            lines.append(f"  {self.outputs[o].name:>14} / {self.inputs[i].name:<10} {mag[k]:10.4g} "
                         f"{self.unit(o, i):<12} at {self.f_hz[k]:8.3f} Hz")
        return "\n".join(lines)


def _names(values):
    """Names from repeatable, comma-separated options; None (all) when not given."""
    if not values:
        return None
    return [n.strip() for v in values for n in v.split(",") if n.strip()]


def cmd_transfer(args):
    model = load_model(args)
    inputs, outputs = _names(args.input), _names(args.output)
    f = _grid(args)
    if args.csv:                      # the CSV's rows, bounded before the responses are computed
        from ..core.limits import check_serialisation

        n_out, n_in = len(outputs or model.outputs), len(inputs or model.inputs)
        check_serialisation(f.size * (1 + 2 * n_out * n_in), "csv",
                            f"the CSV file {args.csv} ({f.size} frequencies x {n_out} outputs x {n_in} inputs)")
    H = model.transfer(f, inputs=inputs, outputs=outputs, route=args.route)     # checks the names
    pick = lambda signals, names: [{s.name: s for s in signals}[n] for n in names] if names else list(signals)  # noqa: E731
    r = TransferTable(f, H, pick(model.outputs, outputs), pick(model.inputs, inputs))
    emit(args, r, r.text(f"frequency response of {model.name}, {f[0]:g}-{f[-1]:g} Hz: peak |H| and its frequency"))


def _road(args):
    """The road the options name, as the API takes it: an ISO 8608 class, or a RoadSpectrum (--gd)."""
    from ..analysis.roads import RoadSpectrum

    return args.road if args.gd is None else RoadSpectrum(args.gd, args.waviness)


def cmd_psd(args):
    model = load_model(args)
    r = model.psd(_grid(args), speed=args.speed, road=_road(args))
    w = _name_width(model.dofs)
    lines = [f"acceleration PSD of {model.name} at {args.speed:g} m/s, {r.road.label}, rms over "
             f"{r.band_hz[0]:g}-{r.band_hz[1]:g} Hz ({r.f_hz.size} points):",
             f"  {'DOF':>{w}} {'rms':>11} {'peak Hz':>8}"]
    for i, d in enumerate(model.dofs):
        lines.append(f"  {d:>{w}} {r.rms[i]:11.4g} {r.peak_hz()[i]:8.2f}  ({model.dof_units[i]}/s²)")
    emit(args, r, "\n".join(lines))


def cmd_time(args):
    import dataclasses

    from ..analysis.roads import ISO8608
    from ..analysis.timeresp import time_grid

    if args.random and (args.amplitude is not None or args.wavelength is not None):
        raise InputError("--amplitude and --wavelength describe the sinusoidal road: not with --random")
    model = load_model(args)
    t = time_grid(model, args.duration, args.dt)
    if args.random:
        road = ISO8608(args.random, args.speed, seed=args.seed)
        what = f"a random ISO 8608 class {args.random} road (seed {args.seed}) at {args.speed:g} m/s"
    else:
        given = {"amplitude": args.amplitude, "wavelength": args.wavelength}
        road = dataclasses.replace(PAPER_SINUSOID, speed=args.speed,
                                   **{k: v for k, v in given.items() if v is not None})
        what = (f"the sinusoidal road ({road.amplitude * 1e3:g} mm, {road.wavelength:g} m wavelength) "
                f"at {args.speed:g} m/s")
    r = model.time_response(t, road)
    peak = np.abs(r.displacement).max(0)
    lines = [f"time response of {model.name} to {what}, {args.duration:g} s: peak |displacement|"]
    w = _name_width(model.dofs)
    lines += [f"  {d:>{w}}: " + (f"{np.degrees(p):.4f} deg" if u == "rad" else f"{p * 1e3:.4f} mm")
              for d, u, p in zip(model.dofs, model.dof_units, peak)]
    lines += [f"  mount {name}: {fit.describe()}" for name, fit in r.mount_approximations]
    from ..analysis.iso2631 import UNITS, shock_measures

    s = shock_measures(r, model.seat)
    extra = s.needs_additional_method()
    lines.append(f"ISO 2631-1 at the seat ({model.seat[0]:g}, {model.seat[1]:g}) m over the record:")
    for ax in s.weighted_rms:
        lines.append(f"  {ax:>8}: a_w = {s.weighted_rms[ax]:.4g} {UNITS[ax]}, "
                     f"VDV = {s.vdv[ax]:.4g} {UNITS[ax].replace('s²', 's^1.75')}, "
                     f"crest factor {s.crest_factor[ax]:.3g}"
                     + (", MTVV/VDV needed (6.3.3)" if extra[ax] else ""))
    emit(args, r, "\n".join(lines), r.notes())


def cmd_comfort(args):
    from ..analysis.comfort import SEAT, comfort
    from ..analysis.iso2631 import UNITS as unit, seat_bands

    model = load_model(args)
    road = _road(args)
    r = comfort(model, args.speed, road, seat=args.seat, at=args.at)
    if args.json:
        from ..core.output import dumps

        sys.stdout.write(dumps(r.to_dict()))
        return
    bands = seat_bands(model, args.speed, road, seat=args.seat, at=args.at)["vertical"]
    seat = f"the seat ({r.seat[0]:g}, {r.seat[1]:g}) m"
    where = seat if r.at == SEAT else f"{r.at} (vertical) and {seat} (fore-aft, pitch)"
    print(f"ISO 2631-1 at {where}, {args.speed:g} m/s, {r.road}, "
          f"{r.band_hz[0]:g}-{r.band_hz[1]:g} Hz ({r.points} points):\n"
          + "\n".join(f"  {k:>8}: a_w = {v:.4f} {unit[k]}" for k, v in r.weighted_rms.items())
          + f"\n  total a_v = {r.total:.4f} m/s² ({', '.join(r.bands)})"
          + "\n  vertical one-third-octave bands (weighted rms, m/s²): "
          + ", ".join(f"{n} Hz {v:.3g}" for n, v in zip(bands.nominal, bands.rms) if v >= 0.01 * bands.rms.max()))


def cmd_compare(args):
    from ..analysis.compare import compare
    from ..core.output import dumps

    model = load_model(args)
    if not model.topology.isolated:
        raise InputError(f"{args.config} already has a rigid powertrain: compare an isolated model")
    c = compare(model, speed=args.speed, road=_road(args))
    if args.json:
        sys.stdout.write(dumps(c.to_dict()))
    else:
        print(c.table())


def _require_matplotlib(command: str) -> None:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise MissingDependency(f"{command} needs matplotlib, which is not installed: "
                                "pip install 'isoride[plot]'") from None


def cmd_report(args):
    _require_matplotlib("isoride report")
    from ..core.output import check_folder_target
    from ..present.report import REPORT_KIND, write_report

    check_folder_target(args.out, REPORT_KIND)      # refused before the figures are computed
    targets = None
    if args.targets:
        from ..studies.targets import load_targets

        targets = load_targets(args.targets)
    path = write_report(load_model(args), args.out, targets=targets)
    print(f"report written to {path}")


class RowBar:
    """A progress bar over ``total`` rows on stderr (tqdm: rows done, rate and time left), where
    stderr is a terminal and tqdm is installed; otherwise calls to it do nothing."""

    def __init__(self, total: int, label: str, unit: str):
        from ..core.output import terminal_bar

        self.bar = terminal_bar(total, label, unit)

    def __call__(self, rows: int):
        if self.bar is not None:
            self.bar.update(rows)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def cmd_sweep(args):
    import time

    from ..studies.distributed import resolve_scheduler
    from ..studies.sweep import parse_varied, sweep

    if args.dofs and args.json:
        raise InputError("--dofs picks the DOFs of the text summary, but --json gives every DOF instead: drop one")
    remote = resolve_scheduler(args.scheduler) is not None      # a bad address: refused first
    threads = resolve_threads(args.threads)                      # and a bad $ISORIDE_THREADS
    if remote or (args.threads is None and args.workers):
        # A cluster's workers count their own cores, and the threads of a local cluster share
        # these (sweep's default): only an explicit --threads travels.
        threads = args.threads
    model = load_model(args)
    varied = parse_varied(model, args.vary)
    dofs = _names(args.dofs) or list(model.dofs)
    unknown = [d for d in dofs if d not in model.dofs]
    if unknown:
        raise InputError(f"--dofs: unknown DOFs {', '.join(unknown)}; this model has {', '.join(model.dofs)}")
    f = _grid(args)
    bar = RowBar(int(np.prod([len(v) for v in varied.values()])), f"sweep {model.name}", "set")
    t0 = time.perf_counter()
    try:
        r = sweep(model, varied, f, args.speed, _road(args), threads=threads, route=args.route,
                  comfort=args.comfort, scheduler=args.scheduler, workers=args.workers, progress=bar)
    finally:
        bar.close()
    dt = time.perf_counter() - t0
    n = r.values.shape[0]
    lines = [f"{n} parameter sets x {args.points} frequencies in {dt:.2f} s "
             f"({n * args.points / dt:.3g} points/s) on {r.where}, {r.road} at {args.speed:g} m/s, "
             f"rms over {f[0]:g}-{f[-1]:g} Hz"]
    unit = {p.name: p.unit for p in model.parameters}

    def at(k):
        """The set's values with units, and a warning where a best value sits on its grid's edge."""
        text = ", ".join(f"{name} = {v:.6g} {unit[name]}" for name, v in zip(r.names, r.values[k]))
        edge = [name for name, v in zip(r.names, r.values[k])
                if len(varied[name]) > 2 and v in (np.min(varied[name]), np.max(varied[name]))]
        return text + (f" (on the edge of the grid of {', '.join(edge)}: widen it)" if edge else "")

    for d in dofs:
        k = r.best(d)
        i = model.dofs.index(d)
        u = f"{model.dof_units[i]}/s²"
        lines.append(f"  lowest rms {d}: {r.rms[k, i]:.4g} {u} at {at(k)} "
                     f"(range {r.rms[:, i].min():.4g}-{r.rms[:, i].max():.4g} {u})")
    if r.comfort is not None:
        k = int(np.argmin(r.comfort))
        lines.append(f"  lowest seat a_v (ISO 2631-1): {r.comfort[k]:.4g} m/s² at {at(k)}")
    emit(args, r, "\n".join(lines))


def cmd_calibrate(args):
    from ..core.output import dumps
    from ..model import load
    from ..studies.calibrate import calibrate
    from ..studies.targets import load_targets

    model = load(args.config)
    targets = load_targets(args.targets)
    free = [f for f in args.free.split(",") if f.strip()]
    result = calibrate(model, targets, free, starts=args.starts, seed=args.seed)
    written = result.write_config(args.out, args.config, rigid_twin=args.rigid_twin)
    if args.json:
        sys.stdout.write(dumps(result.to_dict()))
    else:
        print(result.table())
        print("wrote " + ", ".join(str(d) for d in written))


def cmd_reproduce(args):
    from ..core.output import write_text_atomic
    from ..studies.reproduce import reproduction_page

    text = reproduction_page(args.config, args.targets)
    if args.out:
        write_text_atomic(args.out, text)
        print(f"wrote {args.out}")
    else:
        sys.stdout.write(text)


def register(command, with_config):
    def grid(p, fmin=DEFAULT_BAND_HZ[0], fmax=DEFAULT_BAND_HZ[1], points=DEFAULT_POINTS):
        p.add_argument("--fmin", type=positive, default=fmin, help=f"lowest frequency, Hz (default {fmin:g})")
        p.add_argument("--fmax", type=positive, default=fmax, help=f"highest frequency, Hz (default {fmax:g})")
        p.add_argument("--points", type=positive_int, default=points, help=f"grid points (default {points})")
        p.add_argument("--linear", action="store_true", help="linear grid (default: logarithmic)")

    def outputs(p, csv=True):
        p.add_argument("--json", action="store_true", help="JSON on stdout")
        if csv:
            p.add_argument("--csv", metavar="FILE", type=output_file, help="write the arrays to a CSV file")

    def road(p):
        p.add_argument("--road", default=None, type=str.upper, choices=ROAD_CLASSES,
                       help=f"ISO 8608 class {ROAD_CLASSES[0]}-{ROAD_CLASSES[-1]} (default {DEFAULT_ROAD}; "
                            "not with --gd)")
        p.add_argument("--gd", type=positive, default=None,
                       help="a custom road instead: Gd(n0) in m^3 (n0 = 0.1 cycles/m)")
        p.add_argument("--waviness", type=positive, default=None,
                       help=f"waviness w of the custom road (with --gd; default {DEFAULT_WAVINESS:g})")

    p = with_config(command("modal", cmd_modal, "undamped and damped natural modes"))
    outputs(p)

    p = with_config(command("frf", cmd_frf, "transmissibility (Eq. 9) or acceleration FRF (Eq. 11)"))
    p.add_argument("--kind", choices=KINDS, default=DEFAULT_KIND,
                   help=f"displacement transmissibility or acceleration per road displacement "
                        f"(default {DEFAULT_KIND})")
    p.add_argument("--speed", type=speed_value, default=None, help="m/s, or with its unit: wheelbase-filtered H* (Eq. 12)")
    grid(p)
    outputs(p)

    p = with_config(command("psd", cmd_psd, "acceleration PSD on an ISO 8608 road (Eq. 13)"))
    p.add_argument("--speed", type=speed_value, default=20.0, help="m/s, or with its unit, e.g. '72 km/h' (default 20 m/s)")
    road(p)
    grid(p)
    outputs(p)

    p = with_config(command("transfer", cmd_transfer, "frequency response between named inputs and outputs"))
    p.add_argument("--input", action="append", metavar="NAMES",
                   help="inputs, comma-separated or repeated (default all; e.g. engine_fy, road_front)")
    p.add_argument("--output", action="append", metavar="NAMES",
                   help="outputs, comma-separated or repeated (default all; e.g. iso1_fy,frame_fy)")
    p.add_argument("--route", choices=TRANSFER_ROUTES, default="auto",
                   help="auto, c, c-lu: the C kernel's LU solve where it builds, else NumPy; "
                        "solve: a batched numpy.linalg.solve (default auto)")
    grid(p)
    outputs(p)

    p = with_config(command("time", cmd_time, "time response to a sinusoidal or random road (Eq. 10)"))
    p.add_argument("--speed", type=speed_value, default=PAPER_SINUSOID.speed,
                   help=f"m/s (default {PAPER_SINUSOID.speed:g}, the paper's)")
    p.add_argument("--amplitude", type=finite, default=None,
                   help=f"sinusoid amplitude, m (default {PAPER_SINUSOID.amplitude:g}, the paper's)")
    p.add_argument("--wavelength", type=quantity("m", "m"), default=None,
                   help=f"sinusoid wavelength, m (default {PAPER_SINUSOID.wavelength:g}, the paper's)")
    p.add_argument("--random", metavar="CLASS", type=str.upper, choices=ROAD_CLASSES, default=None,
                   help="a random ISO 8608 road of this class instead")
    p.add_argument("--seed", type=nonnegative_int, default=None,
                   help=f"seed of the random road's phases (with --random; default {DEFAULT_SEED})")
    p.add_argument("--duration", type=quantity("s", "s"), default=DEFAULT_DURATION,
                   help=f"s, or with its unit (default {DEFAULT_DURATION:g} s)")
    p.add_argument("--dt", type=quantity("s", "s"), default=DEFAULT_DT,
                   help=f"sample interval, s: at most half the highest mode's period (default {DEFAULT_DT:g})")
    outputs(p)

    p = with_config(command("comfort", cmd_comfort, "ISO 2631-1 weighted acceleration at the seat"))
    p.add_argument("--speed", type=speed_value, default=20.0, help="m/s, or with its unit, e.g. '72 km/h' (default 20 m/s)")
    p.add_argument("--seat", type=finite, nargs=2, metavar=("X", "Y"), help="seat on the sprung mass from its CoM, m")
    p.add_argument("--at", default=None, metavar="NAME",
                   help="where the vertical acceleration is measured: seat (default), a vertical DOF (e.g. "
                        "y_rider) or a vertical acceleration output (e.g. y_rider_acc, seat_ay); fore-aft and "
                        "pitch stay the seat's")
    road(p)
    outputs(p, csv=False)

    p = with_config(command("compare", cmd_compare, "isolated versus rigid mount"), rigid=False)
    p.add_argument("--speed", type=speed_value, default=20.0, help="m/s, or with its unit, e.g. '72 km/h' (default 20 m/s)")
    road(p)
    outputs(p, csv=False)

    p = with_config(command("sweep", cmd_sweep, "rms acceleration over a grid of parameter values (batched)"))
    p.add_argument("--vary", action="append", required=True, metavar="NAME=LO:HI:N",
                   help="a kernel parameter and its values (SI, multiples of the config's with x, or with "
                        "their unit: iso1_ky=100 N/mm:400 N/mm:7); repeatable")
    p.add_argument("--speed", type=speed_value, default=20.0, help="m/s, or with its unit, e.g. '72 km/h' (default 20 m/s)")
    p.add_argument("--threads", type=positive_int, default=None,
                   help="threads, at most the available cores (default $ISORIDE_THREADS or every core)")
    p.add_argument("--route", choices=ROUTES, default="auto",
                   help="auto: C where it builds, else NumPy modal superposition; c-lu, c-modal: that C "
                        "algorithm; modal; solve: a batched numpy.linalg.solve (default auto)")
    p.add_argument("--dofs", action="append", metavar="NAMES",
                   help="DOFs whose lowest rms the summary names, comma-separated or repeated (default all; "
                        "not with --json; the CSV holds every DOF)")
    p.add_argument("--comfort", action="store_true", help="also the ISO 2631-1 seat value a_v of each set")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="a running Dask scheduler (default $ISORIDE_SCHEDULER, else a local in-process cluster)")
    p.add_argument("--workers", type=positive_int_at_most(MAX_WORKERS), default=None,
                   help=f"threads of the local cluster (default 1, at most {MAX_WORKERS})")
    road(p)
    grid(p)
    outputs(p)

    p = with_config(command("calibrate", cmd_calibrate, "fit free parameters to modal targets"), rigid=False)
    p.add_argument("--targets", required=True,
                   help="a targets file or a shipped set's name (e.g. paper-table1; isoride list shows them)")
    p.add_argument("--free", required=True, help="comma-separated kernel parameter names; a=b ties two")
    p.add_argument("--out", required=True, type=output_file, help="the calibrated config to write")
    p.add_argument("--rigid-twin", default=None, type=output_file,
                   help="also write the fitted values into this rigid-mount config")
    p.add_argument("--starts", type=positive_int_at_most(MAX_STARTS), default=8,
                   help=f"optimiser starts (default 8, at most {MAX_STARTS})")
    p.add_argument("--seed", type=nonnegative_int, default=None,
                   help=f"seed of the random starts (with --starts 2 or more; default {DEFAULT_SEED})")
    p.add_argument("--json", action="store_true", help="the fit as JSON on stdout instead of the table")

    p = with_config(command("reproduce", cmd_reproduce, "the paper's numbers beside the model's (Markdown)"), rigid=False)
    p.add_argument("--targets", default=None,
                   help="a targets file or a shipped set's name (default: the shipped paper-table1)")
    p.add_argument("--out", default=None, type=output_file, help="write to this file")

    p = with_config(command("report", cmd_report, "the paper's figures and tables as PNG, SVG and HTML"))
    p.add_argument("--out", required=True, type=output_folder,
                   help="output folder: new, empty or an earlier report (replaced whole)")
    p.add_argument("--targets", default=None,
                   help="modal targets to set beside the model's: a file or a shipped set's name "
                        "(e.g. paper-table1)")
