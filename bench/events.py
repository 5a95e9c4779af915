"""`make bench`: load cases in time (isoride.analysis.events), the batched C integrator beside the
Python one and a SciPy solve_ivp loop, and what an excursion constraint adds to a generation.

1. Throughput on the kerb bump (kaul2019: 50 mm x 0.4 m at 10 m/s, snubbers, bump stops and tyre
   lift-off, 1.1 s simulated at the default sample step), as parameter sets x simulated seconds per
   wall second: ``case_peaks(engine="c")`` on one and two threads (B sets, the isolators' rates
   scattered), ``engine="python"`` (isoride's integrator set by set), and SciPy's ``solve_ivp``
   (Radau with the exact Jacobian, rtol 1e-8, each contact's event function terminal, restarted
   in the new contact state) on a few sets. The C rows include the Python set-up of each set
   (matrices, static state, the inputs' cubics); the C kernel's own seconds are reported beside.
2. A generation of models/studies/kaul2019-isolators.toml (48 designs in its bounds, a Latin
   hypercube):
   ``study.evaluate`` with its frequency-domain objectives and constraints, and again with an
   ``excursion`` constraint over two load cases (kerb, pull_away) added, at the default sample
   interval and sampled every 1 ms; the ratio of what the constraint adds to what the rest costs,
   on one and two threads, and how far the coarser sampling moves the excursion.
3. The machine's limit: single-core DGEMM (bench/run.py's measure) in the same run.

    .venv/bin/python bench/events.py [--sets 48] [--scipy 2] [--out FILE]
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")    # before NumPy is imported
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import isoride  # noqa: E402
from isoride.analysis import events as ev  # noqa: E402
from isoride.core.contacts import contacts_of  # noqa: E402
from machine import machine  # noqa: E402
from run import peak_gflops  # noqa: E402

CASE = "kerb"
CONSTRAINT_CASES = ["kerb", "pull_away"]
SAMPLED = "1 ms"                 # the constraint again with this sample interval


def scattered(model, B, seed=1):
    """B parameter sets: the isolators' rates scattered by 10 % (normal)."""
    rng = np.random.default_rng(seed)
    P = np.tile(model.parameter_vector(), (B, 1))
    for j, name in enumerate(model.parameter_names):
        if name.startswith("iso") and name.endswith(("_kx", "_ky")):
            P[:, j] *= 1 + 0.1 * rng.standard_normal(B)
    return model.check_params(P)


def scipy_event(model, lc, p, spec, rtol=1e-8):
    """One set's load case by SciPy's Radau, restarted at each change of contact state and at each
    kink of the inputs, its steps at most the sample step (so that it resolves the bump); returns
    the largest isolator deflection in any direction over the solver's own steps."""
    from scipy.integrate import solve_ivp

    run = ev.prepare._prepared(model, lc, p, spec)
    plant = run.setup.plant
    n = plant.n
    Tx, Tu, Tud = ev.batch._tracked_rows(run.setup)
    x, state = run.x0.copy(), tuple(run.state0)
    t, t_end = float(run.times[0]), float(run.times[-1])
    largest = 0.0
    scale = np.abs(x).max() + 1e-3
    kinks = sorted(float(b) for b in lc.breakpoints(ev.prepare._context(model, p, run.setup.inputs)) if 0 < b < t_end)
    while t < t_end:
        mode = ev.plant._Mode(plant, state)
        A = mode.A

        def rhs(tt, xx, mode=mode):
            u, ud = run.signals(np.array([tt]))
            return A @ xx + mode.Bm @ (mode.Bk @ u[0] + mode.Bc @ ud[0] + mode.f0)

        watch = ev.integrator._Watch(plant, state)
        funcs = []
        for ci, what, seg in watch.items:
            c = plant.contacts[ci]

            def g(tt, xx, c=c, ci=ci, what=what, seg=seg):
                u, ud = run.signals(np.array([tt]))
                pen, pend = ev.plant._gap(plant, xx[None, :n], xx[None, n:2 * n], u, ud)
                return float(ev.integrator._Watch.value(c, what, seg, pen[0, ci], pend[0, ci]))
            g.terminal, g.direction = True, 1.0
            funcs.append(g)
        stop = min([k for k in kinks if k > t + 1e-12] + [t_end])      # the inputs' next kink
        r = solve_ivp(rhs, (t, stop), x, method="Radau", jac=lambda tt, xx: A, rtol=rtol, atol=rtol * scale,
                      events=funcs, max_step=run.dt)
        u, ud = run.signals(r.t)
        y = r.y.T @ Tx.T + u @ Tu.T + ud @ Tud.T
        largest = max(largest, float(np.hypot(y[:, 0::2], y[:, 1::2]).max()))
        t, x = float(r.t[-1]), r.y[:, -1].copy()
        if r.status == 0:                  # at a kink or the end: go on in the same state
            continue
        if r.status != 1:
            raise RuntimeError(f"solve_ivp: {r.message}")
        fired = [k for k, te in enumerate(r.t_events) if te.size]
        new = list(state)
        for k in fired:
            ci, what, seg = watch.items[k]
            uu, uud = run.signals(np.array([t]))
            pen, _ = ev.plant._gap(plant, x[None, :n], x[None, n:2 * n], uu, uud)
            new[ci] = ev.integrator._Watch.new_state(plant.contacts[ci], what, seg, float(pen[0, ci]))
        state = tuple(new)
    return largest, run.times[-1] - run.times[0]


def throughput_rows(model, B, n_scipy, log):
    lc = ev.load_case(model, CASE)
    spec = contacts_of(model.config)
    P = scattered(model, B)
    simulated = float(ev.prepare._prepared(model, lc, P[0], spec).times[-1])
    rows = []
    ev.case_peaks(model, CASE, P[:2], engine="c")                  # build the library first
    t0 = time.perf_counter()
    runs = [ev.prepare._prepared(model, lc, p, spec) for p in P]
    setup_s = time.perf_counter() - t0
    del runs
    from isoride.kernels import eventkernel

    kernel = eventkernel.c_events
    for threads in (1, 2):
        inside = [0.0]

        def timed_kernel(*args, **kw):
            t1 = time.perf_counter()
            out = kernel(*args, **kw)
            inside[0] += time.perf_counter() - t1
            return out

        eventkernel.c_events = timed_kernel
        try:
            t0 = time.perf_counter()
            c = ev.case_peaks(model, CASE, P, engine="c", threads=threads)
            wall = time.perf_counter() - t0
        finally:
            eventkernel.c_events = kernel
        rows.append({"engine": f"isoride C, {threads} thread{'s' * (threads > 1)}", "sets": B, "seconds": wall,
                     "c_kernel_seconds": inside[0], "set_seconds_per_second": B * simulated / wall})
        log(f"  C {threads} thread(s): {B} sets in {wall:.2f} s ({B * simulated / wall:.1f} set-s/s), of which the "
            f"C kernel {inside[0]:.2f} s")
    k = max(2, B // 8)
    t0 = time.perf_counter()
    py = ev.case_peaks(model, CASE, P[:k], engine="python")
    wall = time.perf_counter() - t0
    rows.append({"engine": "isoride Python", "sets": k, "seconds": wall, "set_seconds_per_second": k * simulated / wall})
    log(f"  Python: {k} sets in {wall:.2f} s ({k * simulated / wall:.1f} set-s/s)")
    err = max(float(np.abs(a.largest - b.largest).max() / np.abs(b.largest).max()) for a, b in zip(c, py))
    scipy_err = 0.0
    if n_scipy:
        t0 = time.perf_counter()
        for j in range(n_scipy):
            largest, _ = scipy_event(model, lc, P[j], spec)
            scipy_err = max(scipy_err, abs(largest - float(c[j].largest.max())) / float(c[j].largest.max()))
        wall = time.perf_counter() - t0
        rows.append({"engine": "SciPy solve_ivp (Radau, rtol 1e-8)", "sets": n_scipy, "seconds": wall,
                     "set_seconds_per_second": n_scipy * simulated / wall})
        log(f"  SciPy Radau: {n_scipy} sets in {wall:.2f} s ({n_scipy * simulated / wall:.2f} set-s/s)")
    base = rows[0]["set_seconds_per_second"]
    for r in rows:
        r["ratio_vs_c_one_thread"] = r["set_seconds_per_second"] / base
    return {"case": CASE, "simulated_s": simulated, "python_setup_s_per_set": setup_s / B, "rows": rows,
            "c_vs_python_largest_rel": err, "scipy_vs_c_largest_rel": scipy_err}


def generation_rows(model, log):
    from scipy.stats import qmc

    from isoride.core.config import read_toml, resolve_path
    from isoride.studies.study import parse_study

    raw = read_toml(resolve_path("kaul2019-isolators", "study"))
    plain = parse_study(raw, model, "kaul2019-isolators")
    raw_c = dict(raw)
    raw_c["constraints"] = list(raw["constraints"]) + [{"quantity": "excursion", "cases": CONSTRAINT_CASES,
                                                       "max": "6 mm"}]
    constrained = parse_study(raw_c, model, "kaul2019-isolators + excursion")
    raw_s = dict(raw)
    raw_s["constraints"] = list(raw["constraints"]) + [{"quantity": "excursion", "cases": CONSTRAINT_CASES,
                                                       "max": "6 mm", "sample": SAMPLED}]
    sampled = parse_study(raw_s, model, f"kaul2019-isolators + excursion sampled every {SAMPLED}")
    lo, hi = plain.bounds()
    X = qmc.scale(qmc.LatinHypercube(len(lo), seed=1).random(48), lo, hi)
    out = []
    for threads in (1, 2):
        os.environ["ISORIDE_THREADS"] = str(threads)
        for study in (plain, constrained, sampled):     # warm: the library, and each grid's fit of the inputs
            study.evaluate(X[:2])                       # (kept across calls, as across a study's generations)
        best = {"plain": np.inf, "default": np.inf, "sampled": np.inf}
        for _ in range(5):
            for name, study in (("plain", plain), ("default", constrained), ("sampled", sampled)):
                t0 = time.perf_counter()
                study.evaluate(X)
                best[name] = min(best[name], time.perf_counter() - t0)
        row = {"threads": threads, "frequency_domain_s": best["plain"]}
        for name in ("default", "sampled"):
            ratio = (best[name] - best["plain"]) / best["plain"]
            row[name] = {"with_excursion_s": best[name], "added_s": best[name] - best["plain"],
                         "added_over_frequency_domain": ratio}
            log(f"  {threads} thread(s): the study's quantities {best['plain']:.3f} s, with the excursion constraint "
                f"({'sampled every ' + SAMPLED if name == 'sampled' else 'default sampling'}) {best[name]:.3f} s: "
                f"it adds {ratio:.1f}x what the rest costs")
        P = plain.evaluation_sets(X)
        default = constrained.quantities[-1].values(model, P)
        coarse = sampled.quantities[-1].values(model, P)
        row["sampled_vs_default_largest_rel"] = float(np.max(np.abs(coarse - default) / default))
        log(f"  the excursion sampled every {SAMPLED} against the default: within "
            f"{row['sampled_vs_default_largest_rel']:.1e} of the excursion")
        out.append(row)
    os.environ.pop("ISORIDE_THREADS", None)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", type=int, default=48)
    ap.add_argument("--scipy", type=int, default=2, help="sets run through SciPy's solve_ivp (0: none)")
    ap.add_argument("--out", type=Path, default=ROOT / "build" / "bench" / "events.json")
    args = ap.parse_args(argv)
    log = lambda s: print(s, flush=True)  # noqa: E731
    model = isoride.load("kaul2019")
    peaks = [peak_gflops()]
    log(f"single-core DGEMM: {peaks[0]:.1f} GFLOP/s")
    log(f"throughput, {CASE}:")
    through = throughput_rows(model, args.sets, args.scipy, log)
    log("a generation of kaul2019-isolators (48 designs):")
    generation = generation_rows(model, log)
    peaks.append(peak_gflops())
    log(f"single-core DGEMM again: {peaks[-1]:.1f} GFLOP/s")
    result = {"machine": machine(), "cores": os.cpu_count(),
              "dgemm_gflops_before_after": peaks, "throughput": through, "generation": generation}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=2) + "\n")
    tmp.replace(args.out)
    log(f"wrote {args.out}")


if __name__ == "__main__":
    main()
