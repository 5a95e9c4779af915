"""``isoride robust CONFIG --samples N [--study STUDY.toml]``: a Monte Carlo over production scatter."""
from __future__ import annotations

import argparse
import math
import sys
import time

from .options import MAX_WORKERS, nonnegative_int, output_file, positive_int_at_most

__all__ = ["register", "cmd_robust", "sample_count", "PATH_CHOICES"]

PATH_CHOICES = ("auto", "direct", "low-rank")   # isoride.studies.robust.PATHS, without importing it


def sample_count(text: str) -> int:
    """``--samples``: a whole number within the Monte Carlo's bounds."""
    from ..studies.robust import MAX_SAMPLES, MIN_SAMPLES

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if not MIN_SAMPLES <= value <= MAX_SAMPLES:
        raise argparse.ArgumentTypeError(f"must be from {MIN_SAMPLES} to {MAX_SAMPLES}, got {text!r}")
    return value


def _sobol_count(n: int) -> int:
    """``n`` rounded to a power of two (up, unless that passes the bound), said on stderr."""
    from ..studies.robust import MAX_SAMPLES

    if n & (n - 1) == 0:
        return n
    up = 1 << math.ceil(math.log2(n))
    count = up if up <= MAX_SAMPLES else up >> 1
    print(f"isoride: --samples {n} {'rounded up' if count > n else 'rounded down'} to {count}, a power of two: "
          "Sobol points keep their balance only there (--method lhs draws any count)", file=sys.stderr)
    return count


def _percent(share: float) -> str:
    return "n/a" if not math.isfinite(share) else f"{100 * share:.1f} %"


def summary(r, seconds: float) -> str:
    """The text form: per quantity mean ± sigma, the 3-sigma quantiles, P(constraint met) and
    the three parameters whose scatter explains most of its variance."""
    excluded = f", {r.excluded} excluded" if r.excluded else ""
    what = r.study or "natural frequencies"
    lines = [f"{r.model}, {what}: {r.evaluated} of {r.drawn} parameter sets ({r.method}, seed {r.seed}{excluded}), "
             f"{len(r.parameters)} parameters scattered, on {r.where} in {seconds:.2f} s"]
    for q, label in enumerate(r.labels):
        u, k = r.display[q] if r.display else (r.units[q], 1.0)        # as the study writes its bounds
        lines.append(f"  {label} ({u}): {r.mean[q] / k:.5g} ± {r.std[q] / k:.3g} (nominal {r.nominal[q] / k:.5g}), "
                     f"0.135-99.865 %: {r.low[q] / k:.5g} to {r.high[q] / k:.5g}")
        if r.roles[q] == "constraint":
            bounds = " and ".join(f"{side} {b / k:.5g}" for side, b in (("min", r.lower[q]), ("max", r.upper[q]))
                                  if math.isfinite(b))
            lines.append(f"    P({bounds} met) = {r.p_met[q]:.4g}")
        top = ", ".join(f"{name} {_percent(share)}" for name, share in r.top(q))
        r2 = "n/a" if not math.isfinite(r.r2[q]) else f"{r.r2[q]:.3f}"
        lines.append(f"    variance share (linear fit, R² {r2}): {top}")
    return "\n".join(lines)


def cmd_robust(args):
    from ..core.limits import check_serialisation
    from ..core.output import write_csv, write_json
    from ..model import load
    from ..studies.distributed import Pool, resolve_scheduler
    from ..studies.robust import load_robust_study, robust
    from .commands import RowBar

    resolve_scheduler(args.scheduler)                   # bad input: refused before any cluster starts
    model = load(args.config)
    study, scatter = None, None
    if args.study:
        study, scatter, _ = load_robust_study(args.study, model)
    samples = _sobol_count(args.samples) if args.method == "sobol" else args.samples
    bar = RowBar(samples, f"robust {model.name}", "set")
    t0 = time.perf_counter()
    try:
        with Pool(scheduler=args.scheduler, workers=args.workers) as pool:
            r = robust(model, samples, study=study, seed=args.seed, method=args.method, scatter=scatter,
                       pool=pool, progress=bar, path=args.path)
    finally:
        bar.close()
    seconds = time.perf_counter() - t0
    if args.csv:
        check_serialisation(r.values.size + r.samples.size, "csv", f"the CSV file {args.csv}")
        write_csv(args.csv, *r.csv_rows())
    if args.json:
        write_json(r.to_dict(), sys.stdout)
    else:
        print(summary(r, seconds))
    return 0


def register(command, with_config):
    """Add ``robust`` to the command line (``command`` and ``with_config`` as in cli.main)."""
    p = with_config(command("robust", cmd_robust, "tolerances: a Monte Carlo over the parameters' production "
                                                  "scatter (spread, tails, P(constraint met), what drives it)"),
                    rigid=False)
    p.add_argument("--samples", type=sample_count, default=10000,
                   help="parameter sets drawn, 2 to 10000000 (default 10000; a Sobol count is rounded to a "
                        "power of two)")
    p.add_argument("--study", default=None,
                   help="a study file (its objectives and constraints; an optional [scatter] table) or a shipped "
                        "study's name (default: the model's natural frequencies)")
    p.add_argument("--method", choices=("sobol", "lhs"), default="sobol",
                   help="scrambled Sobol sequence or Latin hypercube (default sobol)")
    p.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the draws (default 0)")
    p.add_argument("--path", choices=PATH_CHOICES, default="auto",
                   help="how scattered rates are solved: one LU per set (direct), one factorisation of the nominal "
                        "plus a small solve per set (low-rank), or the faster of the two for the scatter (auto)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="a running Dask scheduler (default $ISORIDE_SCHEDULER, else a local in-process cluster)")
    p.add_argument("--workers", type=positive_int_at_most(MAX_WORKERS), default=None,
                   help=f"threads of the local cluster (default 1, at most {MAX_WORKERS})")
    p.add_argument("--json", action="store_true", help="the statistics as JSON on stdout instead of the text")
    p.add_argument("--csv", default=None, type=output_file,
                   help="every evaluated set to this file: the scattered parameters and every quantity")
