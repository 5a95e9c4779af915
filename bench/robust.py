"""`make bench`: the Monte Carlo over production scatter at scale, the direct path beside the
low-rank one (isoride.kernels.lowrank), in one run.

    .venv/bin/python bench/robust.py [--samples 4096] [--goal-samples 1000000] [--quick]
                                     [--out build/bench/robust.json]

1. ``robust()`` on models/studies/kaul2019-isolators.toml (its two objectives and three
   constraints, the full quantity set) under the production scatter (three sigma 15 %) of every
   stiffness and damping rate (nine connector axes), and of the isolators' rates alone (four);
   masses, lengths and angles held, which the low-rank path needs: samples/s of path="direct"
   and path="low-rank" in this process, on a local Dask cluster of two threads, and as two
   one-thread processes at once (each half the samples, its own seed), and what 1e6 samples
   would take at each rate.
2. Per quantity and per path, samples/s of one thread as the number of scattered rates grows
   (a connector's stiffness, then its damping, which shares its axis: r = ceil(m / 2) axes for m
   rates), and the crossover: the fewest scattered rates at which the low-rank path no longer
   beats the direct one, for each quantity and for the set.
3. The machine's limit: single-core DGEMM (bench/run.py's measure) before and after; each
   low-rank row states the flop rate of its r x r work (:func:`isoride.kernels.lowrank.capacitance_flop_per_point`) and its
   fraction of that peak.
4. Two threads: the C solver (``model.psd``, route "c", rms only, B=256 x N=1000) as two
   independent one-thread processes running at once beside one two-thread process and one
   one-thread process alone, each over the same wall-clock window; the ratio of the two-thread
   run to the independent pair.
5. The goal itself, not extrapolated: 10^6 samples (``--goal-samples``) of the isolators' rates
   on the low-rank path as two one-thread processes at once, each half the samples, timed as
   part 1's (the slower process's robust() call).
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")    # before NumPy is imported
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import math  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import isoride  # noqa: E402
from machine import machine  # noqa: E402
from run import peak_gflops  # noqa: E402
from isoride.kernels.lowrank import capacitance_flop_per_point  # noqa: E402
from isoride.studies.distributed import Pool  # noqa: E402
from isoride.studies.robust import _quantities, load_robust_study, low_rank_plan, robust  # noqa: E402

STUDY = "kaul2019-isolators"
GOAL_SAMPLES, GOAL_S = 10**6, 60.0
# the rates in the order the crossover scatters them: each connector's stiffness, then its damping
RATES = ("iso1_ky", "iso1_cy", "iso1_kx", "iso1_cx", "iso2_ky", "iso2_cy", "iso2_kx", "iso2_cx",
         "k_f", "c_f", "k_r", "c_r", "k_tf", "c_tf", "k_tr", "c_tr", "k_sa", "c_sa")


OUTPUTS = {"seat_av": 3, "frame_force": 2, "rms_acc": 1, "rms_output": 1, "sag": 4, "handling": 1}


def rates_only(model, keep=None):
    """Hold every parameter but the rates ``keep`` (default every stiffness and damping)."""
    keep = keep if keep is not None else [p.name for p in model.parameters
                                          if p.kind.name in ("stiffness", "damping")]
    return {p.name: "0" for p in model.parameters if p.name not in keep}


def timed(fn, rounds=1):
    best = math.inf
    for _ in range(rounds):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


# the scatters of part 1: every rate (nine axes), and the isolators' rates alone (four)
SCATTERS = {"every rate": None, "isolator rates": [n for n in RATES if n.startswith("iso")]}

ROBUST_WORKER = """
import os, sys, time, warnings
os.environ["ISORIDE_THREADS"] = "1"
import isoride
from isoride.studies.distributed import Pool
from isoride.studies.robust import robust
path, samples, seed, start, keep = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]), sys.argv[5]
m = isoride.load("kaul2019")
keep = keep.split(",") if keep else [p.name for p in m.parameters if p.kind.name in ("stiffness", "damping")]
scatter = {p.name: "0" for p in m.parameters if p.name not in keep}
warnings.simplefilter("ignore")
with Pool(local="process") as pool:
    robust(m, 64, study="%s", scatter=scatter, pool=pool, path=path)
    while time.time() < start:
        time.sleep(0.001)
    t = time.perf_counter()
    robust(m, samples, study="%s", seed=seed, scatter=scatter, pool=pool, path=path)
    print(time.perf_counter() - t)
""" % (STUDY, STUDY)


def two_processes(path, samples, keep):
    """samples/s of two robust() processes of one thread each, half the samples each, at once."""
    start = time.time() + 5.0
    half = samples // 2
    procs = [subprocess.Popen([sys.executable, "-c", ROBUST_WORKER, path, str(half), str(seed), repr(start),
                               ",".join(keep or [])], stdout=subprocess.PIPE, text=True) for seed in (1, 2)]
    return 2 * half / max(float(p.communicate()[0]) for p in procs)


def goal_run(samples, log):
    """Part 5: ``samples`` of the isolators' rates on the low-rank path as two processes at once."""
    rate = two_processes("low-rank", samples, SCATTERS["isolator rates"])
    log(f"  {samples} samples, isolator rates, low-rank, 2 processes: {rate:.4g} samples/s, "
        f"{samples / rate:.4g} s (goal {GOAL_S:g} s for {GOAL_SAMPLES})")
    return {"samples": samples, "samples_per_s": rate, "seconds": samples / rate,
            "scatter": "isolator rates", "path": "low-rank", "where": "2 processes"}


def robust_rows(model, samples, log):
    """samples/s of robust() on the study, per scatter, path and where it runs."""
    rows = []
    for scatter, keep in SCATTERS.items():
        for path in ("direct", "low-rank"):
            for where in ("this process", "2 Dask threads", "2 processes"):
                if where == "2 processes":
                    rate, taken = two_processes(path, samples, keep), path
                else:
                    local, workers = ("process", 1) if where == "this process" else ("dask", 2)
                    with Pool(local=local, workers=workers) as pool, warnings.catch_warnings():
                        warnings.simplefilter("ignore", UserWarning)
                        robust(model, 64, study=STUDY, scatter=rates_only(model, keep), pool=pool, path=path)
                        t = time.perf_counter()
                        r = robust(model, samples, study=STUDY, scatter=rates_only(model, keep), pool=pool,
                                   path=path)
                        rate, taken = samples / (time.perf_counter() - t), r.path
                rows.append({"scatter": scatter, "path": path, "where": where, "samples": samples,
                             "samples_per_s": rate, "seconds_for_1e6": GOAL_SAMPLES / rate, "taken": taken})
                log(f"  {scatter:<15} {path:<9} {where:<15} {rate:9.4g} samples/s, 1e6 samples in "
                    f"{GOAL_SAMPLES / rate:8.4g} s")
    return rows


def crossover_rows(model, sets, counts, log):
    """Per count of scattered rates: samples/s of each quantity on one thread, by each path."""
    study, _, _ = load_robust_study(STUDY, model)
    qs = tuple(q for q, *_ in _quantities(model, study))
    names, base = model.parameter_names, model.parameter_vector()
    rng = np.random.default_rng(0)
    rows = []
    for m in counts:
        idx = [names.index(n) for n in RATES[:m]]
        sigma = 0.05 * base[idx]                                  # three sigma 15 %
        t = time.perf_counter()
        plan, refused = low_rank_plan(model, idx, qs, sigma)
        setup = time.perf_counter() - t
        assert plan is not None and not refused, refused
        P = np.tile(base, (sets, 1))
        P[:, idx] += sigma * rng.standard_normal((sets, m))
        dk, dc = plan.rates(P)
        row = {"rates": m, "rank": plan.rank, "setup_s": setup, "quantities": {}}
        for q, evaluator in zip(qs, plan.evaluators):
            direct = sets / timed(lambda: q.values(model, P, {}), rounds=3)
            low = direct if evaluator is None else sets / timed(lambda: evaluator.values(dk, dc), rounds=3)
            entry = {"direct_samples_per_s": direct, "low_rank_samples_per_s": low, "low_rank": evaluator is not None}
            if evaluator is not None and q.kind in OUTPUTS:
                points = evaluator.response.w.size if evaluator.response is not None else 0
                flops = capacitance_flop_per_point(plan.rank, OUTPUTS[q.kind]) * points
                entry.update(points=points, low_rank_gflops=low * flops / 1e9)
            row["quantities"][q.kind] = entry
        full = {path: 1 / sum(1 / e[f"{path}_samples_per_s"] for e in row["quantities"].values())
                for path in ("direct", "low_rank")}
        row.update(direct_samples_per_s=full["direct"], low_rank_samples_per_s=full["low_rank"])
        rows.append(row)
        log(f"  {m:2d} rates (r = {plan.rank}): set {full['direct']:9.4g} direct, {full['low_rank']:9.4g} low-rank "
            "samples/s; " + ", ".join(f"{k} {e['direct_samples_per_s']:.3g}/{e['low_rank_samples_per_s']:.3g}"
                                      for k, e in row["quantities"].items()))
    return rows


def crossover(rows, key=None):
    """(rates, rank) of the first row where the low-rank path is no faster, or None."""
    for row in rows:
        e = row if key is None else row["quantities"][key]
        if e["low_rank_samples_per_s"] <= e["direct_samples_per_s"]:
            return {"rates": row["rates"], "rank": row["rank"]}
    return None


WORKER = """
import os, sys, time
os.environ["OPENBLAS_NUM_THREADS"] = "1"
import numpy as np, isoride
threads, start, window, B, N = (kind(a) for kind, a in zip((int, float, float, int, int), sys.argv[1:]))
m = isoride.load("kaul2019")
P = np.tile(m.parameter_vector(), (B, 1))
P[:, m.parameter_names.index("iso1_ky")] *= np.linspace(0.5, 1.5, B)
f = np.geomspace(0.5, 100, N)
run = lambda: m.psd(f, 20.0, "A", params=P, route="c", threads=threads, rms_only=True)
run()
while time.time() < start:
    time.sleep(0.001)
t0, calls = time.perf_counter(), 0
while time.perf_counter() - t0 < window:
    run()
    calls += 1
print(calls * B * N / (time.perf_counter() - t0))
"""


def concurrent(threads_per_process, window, B=256, N=1000):
    """Points/s of each process, all started together over the same ``window`` seconds."""
    start = time.time() + 4.0                                   # after every process has loaded
    procs = [subprocess.Popen([sys.executable, "-c", WORKER, str(t), repr(start), repr(window), str(B), str(N)],
                              stdout=subprocess.PIPE, text=True) for t in threads_per_process]
    return [float(p.communicate()[0]) for p in procs]


def two_threads(window, repeats, log):
    """The C solver: one thread alone, two one-thread processes at once, one two-thread process."""
    best = {"one_thread_alone": 0.0, "two_independent_one_thread": 0.0, "one_two_thread": 0.0}
    for _ in range(repeats):
        best["one_thread_alone"] = max(best["one_thread_alone"], concurrent([1], window)[0])
        best["two_independent_one_thread"] = max(best["two_independent_one_thread"], sum(concurrent([1, 1], window)))
        best["one_two_thread"] = max(best["one_two_thread"], concurrent([2], window)[0])
    out = {**best, "ratio_two_thread_to_independent_pair": best["one_two_thread"] / best["two_independent_one_thread"],
           "pair_scaling": best["two_independent_one_thread"] / best["one_thread_alone"],
           "two_thread_scaling": best["one_two_thread"] / best["one_thread_alone"],
           "window_s": window, "repeats": repeats, "case": "model.psd route c, rms only, B=256 x N=1000"}
    log(f"  one thread alone {best['one_thread_alone']:.4g}, two independent one-thread processes "
        f"{best['two_independent_one_thread']:.4g}, one two-thread process {best['one_two_thread']:.4g} points/s: "
        f"ratio {out['ratio_two_thread_to_independent_pair']:.3f}")
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("build/bench/robust.json"))
    ap.add_argument("--samples", type=int, default=4096, help="sets per robust() run (default 4096)")
    ap.add_argument("--sets", type=int, default=256, help="sets per crossover measurement (default 256)")
    ap.add_argument("--goal-samples", type=int, default=GOAL_SAMPLES,
                    help=f"samples of part 5, the goal measured (default {GOAL_SAMPLES}; 0 skips it)")
    ap.add_argument("--quick", action="store_true",
                    help="a smoke run: 512 samples, 64 sets, four rate counts, no goal run")
    args = ap.parse_args(argv)
    if args.goal_samples != 0 and not 4 <= args.goal_samples <= 2 * 10**7:
        ap.error(f"--goal-samples must be 0 (no goal run) or from 4 to 2e7 (two processes of half each), "
                 f"got {args.goal_samples}")
    log = lambda s: print(s, flush=True)  # noqa: E731
    samples, sets = (512, 64) if args.quick else (args.samples, args.sets)
    counts = (1, 8, 12, 18) if args.quick else (1, 2, 4, 6, 8, 10, 12, 14, 16, 18)
    load_at_start = os.getloadavg()[0]
    model = isoride.load("kaul2019")
    peaks = [peak_gflops()]
    log(f"single-core DGEMM: {peaks[0]:.1f} GFLOP/s")
    log(f"robust() on {STUDY}, rates scattered (three sigma 15 %), {samples} samples")
    robust_table = robust_rows(model, samples, log)
    log(f"per quantity, one thread, {sets} sets: samples/s direct/low-rank")
    os.environ["ISORIDE_THREADS"] = "1"
    try:
        rows = crossover_rows(model, sets, counts, log)
    finally:
        del os.environ["ISORIDE_THREADS"]
    peaks.append(peak_gflops())
    log(f"single-core DGEMM again: {peaks[-1]:.1f} GFLOP/s")
    peak = max(peaks)
    for row in rows:
        for e in row["quantities"].values():
            if "low_rank_gflops" in e:
                e["fraction_of_peak"] = e["low_rank_gflops"] / peak
    kinds = list(rows[0]["quantities"])
    cross = {"set": crossover(rows), **{k: crossover(rows, k) for k in kinds if rows[0]["quantities"][k]["low_rank"]}}
    said = {k: "none" if v is None else "{} rates (r = {})".format(v["rates"], v["rank"]) for k, v in cross.items()}
    log("crossover (fewest scattered rates at which low-rank is no faster): "
        + ", ".join(f"{k} {text}" for k, text in said.items()))
    log("two threads, the C solver:")
    threads = two_threads(2.0 if args.quick else 3.0, 1 if args.quick else 2, log)
    measured = None
    if not args.quick and args.goal_samples > 0:
        log("the goal, measured:")
        measured = goal_run(args.goal_samples, log)
    best = max(r["samples_per_s"] for r in robust_table)
    from isoride.core.output import dumps, write_text_atomic

    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(args.out, dumps({
        "peak_gflops": peak, "dgemm_gflops_before_after": peaks,
        "goal": {"samples": GOAL_SAMPLES, "seconds": GOAL_S, "cores": 2,
                 "best_samples_per_s": best, "best_seconds_for_goal": GOAL_SAMPLES / best,
                 "met": GOAL_SAMPLES / best <= GOAL_S, "measured": measured,
                 "met_measured": None if measured is None or measured["samples"] != GOAL_SAMPLES
                 else measured["seconds"] <= GOAL_S},
        "robust": robust_table, "crossover": cross, "by_rates": rows, "two_threads": threads,
        "settings": {"model": "kaul2019", "study": STUDY, "scatter": "three sigma 15 % of the rates named",
                     "scatters": {k: v or "every stiffness and damping" for k, v in SCATTERS.items()},
                     "order_of_rates": list(RATES), "samples": samples, "sets": sets,
                     "blas_threads": os.environ["OPENBLAS_NUM_THREADS"],
                     "machine": machine(), "cpus": os.cpu_count(),
                     "load_average_at_start": load_at_start, "load_average_at_end": os.getloadavg()[0]}}))
    log(f"wrote {args.out}")


if __name__ == "__main__":
    main()
