"""`isoride mount fit`: a mount model's parameters fitted to measured |K*| and loss angle.

The fit is a bounded least-squares problem (SciPy) on r = [log|K*|_model - log|K*|_data,
delta_model - delta_data (rad)] over the measured band, in the logarithms of the positive
parameters (alpha, of a fractional model, as it is), from several seeded starts; the best is
kept. Standard errors come from the Jacobian at the optimum: cov = s^2 (J^T J)^-1 with
s^2 = |r|^2 / (m - n), m residuals and n parameters.
"""
from __future__ import annotations

import io
from dataclasses import dataclass

import numpy as np

from ..analysis import mounts
from ..analysis.mounts import read_mount_csv
from ..core.errors import InputError

__all__ = ["register", "fit_mount", "MountFit", "FIT_MODELS"]

FIT_MODELS = ("maxwell", "fractional", "hydraulic")
# --- the models' parameter vectors ------------------------------------------------------------

@dataclass(frozen=True)
class _Form:
    names: tuple            # parameter names, in x order
    units: tuple
    log: tuple              # fitted in log
    build: object           # values (SI) -> Mount
    lower: np.ndarray       # bounds on x
    upper: np.ndarray
    start: object           # rng -> x


def _form(model, terms, f, mag, piston_area, inertance):
    k0 = float(mag[0])
    f_lo, f_hi = float(f[0]), float(f[-1])
    t_lo, t_hi = 1 / (2 * np.pi * f_hi), 1 / (2 * np.pi * f_lo)
    lk = np.log(k0)
    if model == "maxwell":
        if not 1 <= terms <= 8:
            raise InputError(f"--terms must be 1 to 8 for a Maxwell model, got {terms}")
        names = ("k_inf", *[f"k_{i + 1}" for i in range(terms)], *[f"tau_{i + 1}" for i in range(terms)])
        units = ("N/m",) * (terms + 1) + ("s",) * terms
        lower = np.r_[lk - np.log(1e3), [lk - np.log(1e4)] * terms, [np.log(t_lo / 100)] * terms]
        upper = np.r_[lk + np.log(10), [lk + np.log(1e3)] * terms, [np.log(t_hi * 100)] * terms]

        def build(v):
            return mounts.maxwell(v[0], [(v[1 + i], v[1 + i] * v[1 + terms + i]) for i in range(terms)])

        def start(rng):
            taus = np.sort(rng.uniform(np.log(t_lo), np.log(t_hi), terms))
            return np.r_[lk + rng.uniform(-0.5, 0.1), lk + rng.uniform(-4, 0, terms), taus]
    elif model == "fractional":
        names, units = ("k", "tau", "alpha"), ("N/m", "s", "1")
        lower = np.r_[lk - np.log(1e3), np.log(t_lo / 1e4), 1e-3]
        upper = np.r_[lk + np.log(10), np.log(t_hi * 1e4), 0.999]

        def build(v):
            return mounts.fractional(*v)

        def start(rng):
            return np.r_[lk + rng.uniform(-0.5, 0.1), rng.uniform(np.log(t_lo / 10), np.log(t_hi * 10)),
                         rng.uniform(0.05, 0.6)]
    elif model == "hydraulic":
        if piston_area is None or inertance is None:
            raise InputError("a hydraulic fit needs --piston-area and --inertance: K* depends on its seven "
                             "parameters through five combinations only, so A_p and I_i are taken as known")
        A, I_i = piston_area, inertance
        names = ("k_r", "c_r", "C1", "C2", "R_i")
        units = tuple(mounts.HYDRAULIC_UNITS[n] for n in names)
        c1 = A**2 / k0                       # a chamber as stiff as the rubber
        w_lo, w_hi = 2 * np.pi * f_lo, 2 * np.pi * f_hi
        r1 = np.sqrt(I_i / c1)               # the track's characteristic resistance at C1 = c1
        lower = np.r_[lk - np.log(1e3), lk - np.log(w_hi) - np.log(1e4), np.log(c1 / 1e4), np.log(c1 / 1e4),
                      np.log(r1 / 1e4)]
        upper = np.r_[lk + np.log(10), lk - np.log(w_lo) + np.log(10), np.log(c1 * 1e4), np.log(c1 * 1e6),
                      np.log(r1 * 1e4)]

        def build(v):
            k_r, c_r, C1, C2, R_i = v
            return mounts.hydraulic(k_r, c_r, A, C1, C2, I_i, R_i)

        def start(rng):
            C1 = c1 * np.exp(rng.uniform(-2, 2))
            zeta = np.exp(rng.uniform(np.log(0.05), np.log(1.0)))
            return np.log([k0 * np.exp(rng.uniform(-1, 0)), k0 / w_hi * np.exp(rng.uniform(-3, 0)), C1,
                           C1 * np.exp(rng.uniform(0, 5)), 2 * zeta * np.sqrt(I_i / C1)])
    else:
        raise InputError(f"--model must be one of {', '.join(FIT_MODELS)}, got {model!r}")
    log = tuple(not (model == "fractional" and n == "alpha") for n in names)
    return _Form(names, units, log, build, lower, upper, start)


def _values(form, x):
    return np.where(form.log, np.exp(np.minimum(x, 700)), x)


@dataclass(frozen=True)
class MountFit:
    """The best fit of a model to data: values (SI), standard errors, the worst errors."""

    model: str
    names: tuple
    units: tuple
    values: np.ndarray
    std_errors: np.ndarray
    mount: object                  # the fitted mounts.Mount
    f: np.ndarray
    magnitude: np.ndarray
    loss_angle: np.ndarray
    worst_magnitude_pct: float     # largest | |K*|_model / |K*|_data - 1 |, %
    worst_loss_angle_deg: float    # largest |delta_model - delta_data|, deg
    starts: int

    def table(self) -> str:
        lines = [f"{self.model} fit to {self.f.size} points, {self.f[0]:g}-{self.f[-1]:g} Hz "
                 f"(best of {self.starts} starts):"]
        for n, u, v, s in zip(self.names, self.units, self.values, self.std_errors):
            lines.append(f"  {n:<8} {v:>13.6g} {u:<8} std. error {s:.3g} ({100 * s / abs(v):.3g} %)")
        lines.append(f"  static stiffness K*(0) = {self.mount.static:.6g} N/m")
        lines.append(f"  worst error over the band: |K*| {self.worst_magnitude_pct:.3g} %, "
                     f"delta {self.worst_loss_angle_deg:.3g} deg")
        return "\n".join(lines)

    def fragment(self, source="") -> str:
        """A ``mount = {...}`` line for an ``[[isolators]]`` table, with what it assumes."""
        v = dict(zip(self.names, self.values))
        if self.model == "maxwell":
            n = (len(self.names) - 1) // 2
            branches = ", ".join(f'["{v[f"k_{i}"]:.9g} N/m", "{v[f"k_{i}"] * v[f"tau_{i}"]:.9g} N*s/m"]'
                                 for i in range(1, n + 1))
            body = f'model = "maxwell", branches = [{branches}]'
        elif self.model == "fractional":
            body = f'model = "fractional", tau = "{v["tau"]:.9g} s", alpha = {v["alpha"]:.9g}'
        else:
            A, I_i = self.mount.values["A_p"], self.mount.values["I_i"]
            body = (f'model = "hydraulic", c_r = "{v["c_r"]:.9g} N*s/m", A_p = "{A:.9g} m^2", '
                    f'C1 = "{v["C1"]:.9g} m^5/N", C2 = "{v["C2"]:.9g} m^5/N", I_i = "{I_i:.9g} kg/m^4", '
                    f'R_i = "{v["R_i"]:.9g} N*s/m^5"')
        return (f"# isoride mount fit{' ' + source if source else ''} --model {self.model}: worst error "
                f"|K*| {self.worst_magnitude_pct:.3g} %, delta {self.worst_loss_angle_deg:.3g} deg over "
                f"{self.f[0]:g}-{self.f[-1]:g} Hz.\n"
                f"# In an [[isolators]] table (mount_x / mount_y for one axis); the axis' stiffness is the\n"
                f"# static stiffness K*(0): set it to {self.mount.static:.9g} N/m ({self.mount.static / 1e3:.6g} N/mm).\n"
                f"mount = {{ {body} }}\n")


def fit_mount(f, magnitude, loss_angle, model="maxwell", terms=3, piston_area=None, inertance=None, starts=8,
              seed=0) -> MountFit:
    """The best of ``starts`` bounded least-squares fits of ``model`` to |K*| (N/m) and delta (rad)."""
    from scipy.optimize import least_squares

    f, mag, delta = (np.asarray(x, float) for x in (f, magnitude, loss_angle))
    if starts < 1:
        raise InputError(f"--starts must be at least 1, got {starts}")
    form = _form(model, terms, f, mag, piston_area, inertance)
    n = len(form.names)
    if 2 * f.size <= n:
        raise InputError(f"{f.size} points cannot fix the {n} parameters of a {model} model")
    log_mag = np.log(mag)

    def residual(x):
        K = form.build(_values(form, x)).K(f)
        return np.r_[np.log(np.abs(K)) - log_mag, np.angle(K) - delta]

    rng = np.random.default_rng(seed)
    best = None
    with np.errstate(all="ignore"):
        for _ in range(starts):
            x0 = np.clip(form.start(rng), form.lower + 1e-9, form.upper - 1e-9)
            try:
                r = least_squares(residual, x0, bounds=(form.lower, form.upper), method="trf", x_scale=1.0,
                                  ftol=1e-15, xtol=1e-15, gtol=1e-15, max_nfev=4000 * n, jac="3-point")
            except (InputError, ValueError):
                continue
            if np.isfinite(r.cost) and (best is None or r.cost < best.cost):
                best = r
    if best is None:
        raise InputError(f"no start of the {model} fit converged")
    x = best.x
    if model == "maxwell":                                 # branches in order of tau
        t = (len(x) - 1) // 2
        order = np.argsort(x[1 + t:])
        x = np.r_[x[0], x[1:1 + t][order], x[1 + t:][order]]
        best.jac = np.c_[best.jac[:, :1], best.jac[:, 1:1 + t][:, order], best.jac[:, 1 + t:][:, order]]
    values = _values(form, x)
    J = best.jac
    dof = max(J.shape[0] - n, 1)
    s2 = 2 * best.cost / dof
    cov = s2 * np.linalg.pinv(J.T @ J)
    se_x = np.sqrt(np.maximum(np.diag(cov), 0))
    se = np.where(form.log, values * se_x, se_x)
    mount = form.build(values)
    K = mount.K(f)
    worst_mag = float(np.max(np.abs(np.abs(K) / mag - 1))) * 100
    worst_delta = float(np.degrees(np.max(np.abs(np.angle(K) - delta))))
    return MountFit(model, form.names, form.units, values, se, mount, f, mag, delta, worst_mag, worst_delta,
                    starts)


FIGURE_FORMATS = ("png", "pdf", "svg")     # --plot's, read from the file's name


def _figure_format(path) -> str:
    """The figure's format from its file's name (``fit.pdf``: pdf), one of :data:`FIGURE_FORMATS`."""
    from pathlib import Path

    fmt = Path(path).suffix.lower().lstrip(".")
    if fmt not in FIGURE_FORMATS:
        raise InputError(f"--plot {path}: the figure's format is read from its name, which must end in "
                         f"{', '.join('.' + f for f in FIGURE_FORMATS)}")
    return fmt


def _figure(fit, path) -> bytes:
    """The fit's figure, in the format ``path`` names, as bytes (written by the caller)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fg = np.geomspace(fit.f[0], fit.f[-1], 400)
    K = fit.mount.K(fg)
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 6.0))
    a1.loglog(fit.f, fit.magnitude / 1e3, "o", ms=3, label="data")
    a1.loglog(fg, np.abs(K) / 1e3, "-", label=f"{fit.model} fit")
    a1.set_ylabel("|K*| (N/mm)")
    a1.legend()
    a2.semilogx(fit.f, np.degrees(fit.loss_angle), "o", ms=3, label="data")
    a2.semilogx(fg, np.degrees(np.angle(K)), "-", label=f"{fit.model} fit")
    a2.set_ylabel("loss angle delta (deg)")
    a2.set_xlabel("f (Hz)")
    for a in (a1, a2):
        a.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format=_figure_format(path), dpi=120)
    plt.close(fig)
    return buf.getvalue()


def cmd_mount(args):
    from ..core.output import check_apart, write_files_atomic
    from ..core.units import parse_quantity

    known = {}
    for option, text, unit, example in (("--piston-area", args.piston_area, "m^2", "50 cm^2"),
                                        ("--inertance", args.inertance, "kg/m^4", "5e6 kg/m^4")):
        if text is None:
            continue
        if args.model != "hydraulic":
            raise InputError(f"{option} applies to --model hydraulic only")
        try:
            known[option] = parse_quantity(text, unit)
        except ValueError as exc:
            raise InputError(f"{option} {text!r}: {exc} (e.g. '{example}')") from None
        if not 0 < known[option] < float("inf"):
            raise InputError(f"{option} must be positive and finite, got {text!r}")
    if args.model != "maxwell" and args.terms != 3:
        raise InputError("--terms applies to --model maxwell only")
    check_apart([("DATA", args.data)], [("--out", args.out, False), ("--plot", args.plot, False)])
    if args.plot:                                     # before the fit: the name's format, the extra
        _figure_format(args.plot)
        from .commands import _require_matplotlib

        _require_matplotlib("mount fit --plot")
    f, mag, delta = read_mount_csv(args.data)
    fit = fit_mount(f, mag, delta, args.model, args.terms, known.get("--piston-area"), known.get("--inertance"),
                    args.fit_starts, args.seed)
    files = [(args.plot, _figure(fit, args.plot))] if args.plot else []
    if args.out:
        files.append((args.out, fit.fragment(args.data).encode("utf-8")))
    write_files_atomic(files)                         # both files or neither
    print(fit.table())


def register(command, with_config):
    from .options import MAX_STARTS, nonnegative_int, output_file, positive_int, positive_int_at_most

    p = command("mount", cmd_mount, "fit a mount model (Maxwell, fractional, hydraulic) to measured |K*| and "
                                    "loss angle")
    p.add_argument("action", choices=("fit",), help="what to do: fit a model to DATA")
    p.add_argument("data", metavar="DATA", help="CSV with columns 'f (Hz)', '|K*| (N/m)' (or N/mm), 'delta (deg)'")
    p.add_argument("--model", choices=FIT_MODELS, default="maxwell", help="the model to fit (default maxwell)")
    p.add_argument("--terms", type=positive_int, default=3, help="Maxwell branches (default 3)")
    p.add_argument("--piston-area", default=None, metavar="AREA",
                   help="a hydraulic mount's piston area A_p, with its unit (e.g. '50 cm^2'): taken as known")
    p.add_argument("--inertance", default=None, metavar="I",
                   help="a hydraulic mount's track inertance I_i (rho L / area of the track, e.g. '5e6 kg/m^4'): "
                        "taken as known")
    p.add_argument("--starts", dest="fit_starts", type=positive_int_at_most(MAX_STARTS), default=8,
                   help=f"random starts of the fit (default 8, at most {MAX_STARTS})")
    p.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the random starts (default 0)")
    p.add_argument("--out", type=output_file, default=None, metavar="FILE",
                   help="write a config fragment (mount = {...}) to paste into an [[isolators]] table")
    p.add_argument("--plot", type=output_file, default=None, metavar="FIGURE",
                   help="draw |K*| and delta against f, data and model, in the format the name ends in "
                        f"({', '.join('.' + f for f in FIGURE_FORMATS)})")
