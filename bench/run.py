"""`make bench`: isoride's PSD routes beside what users would pick instead, in one run.

The paper's model (kaul2019) with one stiffness (the front isolator's vertical rate) varied
over B parameter sets, N frequencies; acceleration FRF -> wheelbase filter -> PSD on ISO 8608
class A at 20 m/s. Throughput is frequency points per second, from the fastest of several
rounds (on a shared machine the other rounds measure its neighbours as much as the code);
each route's accuracy is its largest relative PSD error against the Python loop on the
parameter sets both computed. BLAS runs on one thread so that the one-core rows compare.

The hardware's figure comes from the same run: single-core DGEMM (NumPy matmul of 2000 x 2000
matrices, BLAS limited to one thread in a subprocess), measured before and right after the
main case, the higher of the two as ``peak_gflops``; every row states ``gflops`` = points/s x
:data:`FLOP_PER_POINT` and its ``fraction_of_peak``. FLOP_PER_POINT is the work of a dense
LU solve, the unit of the comparison; the C kernel's symmetric path does less of it on the
same problem (the structural zeros of Z skipped), so its fraction measures points per DGEMM
flop, not the kernel's own flop rate.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")    # before NumPy is imported
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import isoride  # noqa: E402
from isoride.kernels.lowrank import lu_flop_per_point  # noqa: E402
from machine import machine  # noqa: E402
from isoride.analysis.roads import road_spectrum  # noqa: E402

SPEED, ROAD, VARIED = 20.0, "A", "iso1_ky"


FLOP_PER_POINT = lu_flop_per_point(8)     # isoride.kernels.lowrank's count of the LU route

DGEMM = """
import time, numpy as np
n = {n}
a, b = np.random.default_rng(0).random((2, n, n))
best = float("inf")
for _ in range({rounds}):
    t = time.perf_counter()
    a @ b
    best = min(best, time.perf_counter() - t)
print(2 * n**3 / best / 1e9)
"""


def peak_gflops(n=2000, rounds=7) -> float:
    """Single-core DGEMM GFLOP/s: NumPy matmul with BLAS on one thread, in a subprocess."""
    env = {**os.environ, **{k: "1" for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                                             "BLIS_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")}}
    out = subprocess.run([sys.executable, "-c", DGEMM.format(n=n, rounds=rounds)], env=env, check=True,
                         capture_output=True, text=True)
    return float(out.stdout)


def grid(n):
    return np.geomspace(0.5, 100.0, n)


def parameter_sets(model, B):
    P = np.tile(model.parameter_vector(), (B, 1))
    P[:, model.parameter_names.index(VARIED)] *= np.linspace(0.5, 1.5, B)
    return P


def road_weight(f):
    return (2 * np.pi * f) ** 4 * road_spectrum(ROAD).temporal(f, SPEED)


def route_loop(model, f, P):
    """A Python loop: numpy.linalg.solve at every frequency of every set."""
    W, ip = road_weight(f), model.parameter_names.index("p")
    out = np.empty((len(P), f.size, len(model.dofs)))
    for b, p in enumerate(P):
        M, C, K, Kh, Ch = model.matrices(p)
        for k, fk in enumerate(f):
            w = 2 * np.pi * fk
            u = np.array([1.0, np.exp(-1j * w * p[ip] / SPEED)])
            x = np.linalg.solve(K - w * w * M + 1j * w * C, (Kh + 1j * w * Ch) @ u)
            out[b, k] = np.abs(x) ** 2 * W[k]
    return out


def route_batched_solve(model, f, P):
    """One batched numpy.linalg.solve over the (N, n, n) stack of each set."""
    W, ip = road_weight(f), model.parameter_names.index("p")
    w = 2 * np.pi * f
    out = np.empty((len(P), f.size, len(model.dofs)))
    for b, p in enumerate(P):
        M, C, K, Kh, Ch = model.matrices(p)
        Z = K[None] - (w**2)[:, None, None] * M + 1j * w[:, None, None] * C
        u = np.stack([np.ones_like(w), np.exp(-1j * w * p[ip] / SPEED)], -1)
        rhs = np.einsum("nij,nj->ni", Kh[None] + 1j * w[:, None, None] * Ch[None], u)
        x = np.linalg.solve(Z, rhs[..., None])[..., 0]
        out[b] = np.abs(x) ** 2 * W[:, None]
    return out


def route_control(model, f, P):
    """python-control's frequency_response on the state-space form of each set."""
    import control

    W, ip = road_weight(f), model.parameter_names.index("p")
    w = 2 * np.pi * f
    n = len(model.dofs)
    out = np.empty((len(P), f.size, n))
    for b, p in enumerate(P):
        M, C, K, Kh, Ch = model.matrices(p)
        Minv = np.linalg.inv(M)
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
        Bu = np.vstack([np.zeros((n, 2)), Minv @ Kh])
        Bd = np.vstack([np.zeros((n, 2)), Minv @ Ch])
        # x~ = x - Bd u removes the input rate: x~' = A x~ + (A Bd + Bu) u, q = [I 0] x~.
        sys_ = control.ss(A, A @ Bd + Bu, np.hstack([np.eye(n), np.zeros((n, n))]), np.zeros((n, 2)))
        resp = control.frequency_response(sys_, w)
        H = np.moveaxis(np.asarray(resp.complex), -1, 0)            # (N, n, 2)
        x = H[..., 0] + H[..., 1] * np.exp(-1j * w * p[ip] / SPEED)[:, None]
        out[b] = np.abs(x) ** 2 * W[:, None]
    return out


def route_isoride(route, threads, rms_only=False):
    """model.psd's values (B, N, n), or with ``rms_only`` its rms (B, n): the same solve without
    writing the (B, N, n) PSD, as sweeps and layout studies call it."""
    def run(model, f, P):
        r = model.psd(f, SPEED, ROAD, params=P, route=route, threads=threads, rms_only=rms_only)
        return r.rms if rms_only else r.values
    return run


ROUTES = [  # name, function, parameter sets used (slow routes run on a subset)
    ("loop", route_loop, 10),
    ("numpy-batched-solve", route_batched_solve, 100),
    ("python-control", route_control, 10),
    ("isoride-numpy", route_isoride("modal", 1), None),
    ("isoride-c-1t", route_isoride("c", 1), None),
    ("isoride-c-2t", route_isoride("c", 2), None),
    ("isoride-c-rms-1t", route_isoride("c", 1, rms_only=True), None),    # rms only: no (B, N, n) output
    ("isoride-c-rms-2t", route_isoride("c", 2, rms_only=True), None),
    ("isoride-c-lu-1t", route_isoride("c-lu", 1), None),         # the C routes alone, for the record
    ("isoride-c-lu-2t", route_isoride("c-lu", 2), None),
    ("isoride-c-modal-1t", route_isoride("c-modal", 1), None),
]


def measure(fn, model, f, P, rounds):
    fn(model, f, P[:2])                                   # warm up (C build, caches)
    times, out = [], None
    for _ in range(rounds):
        t = time.perf_counter()
        out = fn(model, f, P)
        times.append(time.perf_counter() - t)
    return len(P) * f.size / min(times), out


def case(model, B, N, rounds, log):
    f, P = grid(N), parameter_sets(model, B)
    rows, results = [], {}
    for name, fn, subset in ROUTES:
        if B == 1 and name.endswith("-2t"):
            continue                                       # threads split the batch: B = 1 has one
        part = P if subset is None else P[:min(subset, B)]
        pps, out = measure(fn, model, f, part, rounds if subset is None else max(1, rounds // 2))
        results[name] = out
        gflops = pps * FLOP_PER_POINT / 1e9
        rows.append({"case": f"B={B} x N={N}", "name": name, "points_per_s": pps, "sets_timed": len(part),
                     "gflops": gflops})
        log(f"  {name:<22} {pps:12.4g} points/s  {gflops:7.2f} GFLOP/s  ({len(part)} sets)")
    ref = results["loop"]
    ref_rms = np.sqrt(np.trapezoid(ref, f, axis=1))
    base = {r["name"]: r["points_per_s"] for r in rows}
    for r in rows:
        got = results[r["name"]][:len(ref)]
        ref_row = ref_rms if got.ndim == 2 else ref        # an rms-only row: against the loop's rms
        r["ratio_vs_loop"] = r["points_per_s"] / base["loop"]
        r["ratio_vs_control"] = r["points_per_s"] / base["python-control"]
        r["max_rel_err"] = float(np.max(np.abs(got - ref_row) / ref_row))
    return rows


# Named signals: engine force and front road to mount, frame and seat outputs (model.transfer).
TRANSFER_INPUTS = ("engine_fy", "road_front")
TRANSFER_OUTPUTS = ("iso1_fy", "iso2_fy", "frame_fy", "frame_m", "seat_ay")


def transfer_loop(model, f, P):
    """A Python loop: numpy.linalg.solve at every frequency of every set, then the output rows."""
    from isoride.analysis.transfer import input_signals, output_signals, signal_matrices

    cols = [[s.name for s in input_signals(model)].index(n) for n in TRANSFER_INPUTS]
    rows = [[s.name for s in output_signals(model)].index(n) for n in TRANSFER_OUTPUTS]
    out = np.empty((len(P), f.size, len(rows), len(cols)), complex)
    for b, p in enumerate(P):
        M, C, K, Bk, Bc, Cq, Cv, Ca, Du, Dud = signal_matrices(model, p)
        for k, fk in enumerate(f):
            w = 2 * np.pi * fk
            X = np.linalg.solve(K - w * w * M + 1j * w * C, (Bk + 1j * w * Bc)[:, cols])
            out[b, k] = ((Cq + 1j * w * Cv - w * w * Ca) @ X + (Du + 1j * w * Dud)[:, cols])[rows]
    return out


def transfer_isoride(route, threads):
    def run(model, f, P):
        return model.transfer(f, inputs=TRANSFER_INPUTS, outputs=TRANSFER_OUTPUTS, params=P, route=route,
                              threads=threads)
    return run


TRANSFER_ROUTES = [
    ("transfer-loop", transfer_loop, 10),
    ("transfer-isoride-numpy", transfer_isoride("solve", 1), 100),
    ("transfer-isoride-c-1t", transfer_isoride("c", 1), None),
    ("transfer-isoride-c-2t", transfer_isoride("c", 2), None),
]


def transfer_case(model, B, N, rounds, log):
    """Points/s of model.transfer (2 inputs x 5 outputs) per route, and each route's largest
    error relative to the loop's largest value of each output and input."""
    f, P = grid(N), parameter_sets(model, B)
    rows, results = [], {}
    for name, fn, subset in TRANSFER_ROUTES:
        part = P if subset is None else P[:min(subset, B)]
        pps, out = measure(fn, model, f, part, rounds if subset is None else max(1, rounds // 2))
        results[name] = out
        rows.append({"case": f"B={B} x N={N}", "name": name, "points_per_s": pps, "sets_timed": len(part)})
        log(f"  {name:<24} {pps:12.4g} points/s  ({len(part)} sets)")
    ref = results["transfer-loop"]
    scale = np.abs(ref).max(axis=1, keepdims=True)
    for r in rows:
        r["ratio_vs_loop"] = r["points_per_s"] / rows[0]["points_per_s"]
        r["max_rel_err"] = float(np.max(np.abs(results[r["name"]][:len(ref)] - ref) / scale))
    return rows


def _committed_topologies():
    import importlib

    from isoride import generated
    from isoride.core.topology import Topology

    return [Topology.of_kernel(importlib.import_module(f"isoride.generated.{n}")) for n in generated.TOPOLOGIES]


def derive_timings():
    from isoride.derive.build import derive_files

    out = {}
    for top in _committed_topologies():
        t = time.perf_counter()
        derive_files(top)
        out[top.name] = time.perf_counter() - t
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "isoride.derive", "--out", tmp], check=True, capture_output=True)
        out["all (make derive, 2 processes)"] = time.perf_counter() - t
    return out


def first_use_timings():
    """What the first use of a topology without a committed kernel costs, per committed
    topology: the kernel's derivation, the C compile (the flags the loader tries first) and,
    apart, the sensitivities' derivation (made when a gradient first asks), in seconds."""
    from isoride.derive.build import derive_files, derive_sensitivities
    from isoride.kernels.cbuild import BUILD_FLAGS, OPTIONAL_FLAGS
    from isoride.kernels.loader import solver_dir

    out = {}
    for top in _committed_topologies():
        t = time.perf_counter()
        files = derive_files(top, sensitivities=False)
        t_kernel = time.perf_counter() - t
        t = time.perf_counter()
        derive_sensitivities(top)
        t_sens = time.perf_counter() - t
        with tempfile.TemporaryDirectory() as tmp:
            for fname, text in files.items():
                Path(tmp, fname).write_text(text)
            t = time.perf_counter()
            subprocess.run(["cc", *BUILD_FLAGS, *OPTIONAL_FLAGS[0], f"-I{solver_dir()}", f"-I{tmp}", "-o",
                            str(Path(tmp, "k.so")), str(Path(tmp, f"{top.name}.c")), "-lm"], check=True)
            t_cc = time.perf_counter() - t
        out[top.name] = {"dofs": len(top.dofs), "derive_kernel": t_kernel, "c_compile": t_cc,
                         "derive_sensitivities": t_sens}
    return out


def import_time(rounds=7):
    def run(code):
        ts = []
        for _ in range(rounds):
            t = time.perf_counter()
            subprocess.run([sys.executable, "-c", code], check=True)
            ts.append(time.perf_counter() - t)
        return statistics.median(ts)
    code = "import sys, isoride; m = isoride.load('kaul2019'); assert 'sympy' not in sys.modules"
    return {"python -c pass": run("pass"), "import isoride": run("import sys, isoride; assert 'sympy' not in sys.modules"),
            "import isoride + load kaul2019": run(code)}


def calibration_time():
    from isoride.studies.calibrate import calibrate
    from isoride.core.config import models_dir
    from isoride.studies.targets import load_targets

    model = isoride.load("kaul2019")
    targets = load_targets(models_dir() / "targets" / "paper-table1.toml")
    free = "c_f,c_r,c_tf,c_tr,iso1_cx=iso2_cx,iso1_cy,iso2_cy,c_sa,k_sa,alpha_sa".split(",")
    t = time.perf_counter()
    calibrate(model, targets, free, starts=8, seed=0)
    return time.perf_counter() - t


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("build/bench/results.json"),
                    help="results file (default build/bench/results.json; `make bench-update` writes bench/results.json)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="B = 100 instead of 1000 (a smoke run)")
    ap.add_argument("--no-timings", action="store_true",
                    help="skip the derivation, start-up and calibration timings (the routes only)")
    args = ap.parse_args(argv)
    log = lambda s: print(s, flush=True)  # noqa: E731
    load_at_start = os.getloadavg()[0]
    model = isoride.load("kaul2019")
    B = 100 if args.quick else 1000
    peaks = [peak_gflops()]
    log(f"single-core DGEMM: {peaks[0]:.1f} GFLOP/s; LU route: {FLOP_PER_POINT} flop per point")
    rows = []
    for b, n in ((B, 1000), (1, 100), (1, 10000)):
        log(f"case B={b} x N={n}")
        rows += case(model, b, n, args.rounds, log)
        if b == B:      # DGEMM again right after the main case; the higher figure is the peak
            peaks.append(peak_gflops())
            log(f"single-core DGEMM again: {peaks[-1]:.1f} GFLOP/s")
    peak = max(peaks)
    for r in rows:
        r["fraction_of_peak"] = r["gflops"] / peak
    log("\n" + f"{'case':<16} {'route':<22} {'points/s':>11} {'GFLOP/s':>8} {'of peak':>8} {'x loop':>8} "
        f"{'x control':>10} {'max rel err':>12}")
    for r in rows:
        log(f"{r['case']:<16} {r['name']:<22} {r['points_per_s']:11.4g} {r['gflops']:8.2f} "
            f"{r['fraction_of_peak']:8.1%} {r['ratio_vs_loop']:8.1f} {r['ratio_vs_control']:10.1f} "
            f"{r['max_rel_err']:12.2g}")
    log(f"transfer {', '.join(TRANSFER_INPUTS)} -> {', '.join(TRANSFER_OUTPUTS)}, B={B} x N=1000")
    transfer_rows = transfer_case(model, B, 1000, args.rounds, log)
    for r in transfer_rows:
        log(f"{r['case']:<16} {r['name']:<24} {r['points_per_s']:11.4g} points/s {r['ratio_vs_loop']:8.1f} x loop "
            f"{r['max_rel_err']:12.2g} max rel err")
    timings = {} if args.no_timings else {"derive_s": derive_timings(), "first_use_s": first_use_timings(),
                                          "startup_s": import_time(),
                                          "calibrate_paper_s": calibration_time()}
    log("\n" + json.dumps(timings, indent=2))
    from isoride.core.output import dumps, write_text_atomic

    batch = [r for r in rows if r["case"] == f"B={B} x N=1000"]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(args.out, dumps({"peak_gflops": peak, "dgemm_gflops_before_after": peaks, "flop_per_point": FLOP_PER_POINT, "rows": batch, "single_set_rows": [r for r in rows if r not in batch],
                                       "transfer_rows": transfer_rows,
                                       "timings": timings, "settings": {
                                           "model": "kaul2019", "varied": VARIED, "speed": SPEED, "road": ROAD,
                                           "grid": "geomspace(0.5, 100, N) Hz", "rounds": args.rounds,
                                           "blas_threads": os.environ["OPENBLAS_NUM_THREADS"],
                                           "machine": machine(),
                                           "cpus": os.cpu_count(),
                                           "load_average_at_start": load_at_start}}))
    log(f"wrote {args.out}")


if __name__ == "__main__":
    main()
