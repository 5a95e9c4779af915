"""`make bench`: the C transfer route with frequency-dependent mounts beside Kelvin-Voigt, in one run.

kaul2019 as shipped (Kelvin-Voigt isolators) and with a mount model on every isolator axis (the
hydraulic one on the vertical axes, as a hydraulic mount is built), B parameter sets (the front
isolator's vertical rate varied, as in bench/run.py's transfer case) x N frequencies, two inputs to
five outputs through ``model.transfer(route="c")``: the C solver, with the mounts' rank-one
corrections in factored form (``isoride.analysis.mounts.mount_factors``: each axis' frequency
dependence once per group of sets sharing its mount's own parameters, three numbers per set), from
which C forms each set's Delta in the thread that solves it, per block of frequencies, and adds it
to Z and to the outputs. Throughput is frequency points per second (sets x frequencies / s), the
fastest of several rounds in which the models take turns; each row's ``ratio_vs_kelvin_voigt`` is
its points/s over the Kelvin-Voigt row's at the same thread count. Accuracy: the largest error
against ``route="solve"`` on 10 sets, relative to each response's peak over frequency.

The table row takes the shipped table models/mounts/rubber-mount.csv (5-300 Hz, hence the grid)
as a config's ``table`` mount on every axis. The sets share their mounts' own parameters (one
group per axis): K*'s frequency dependence is evaluated once per axis and chunk of sets.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")    # before NumPy is imported
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import isoride  # noqa: E402
from machine import machine  # noqa: E402
from isoride.analysis import mounts  # noqa: E402

VARIED = "iso1_ky"
INPUTS = ("engine_fy", "road_front")
OUTPUTS = ("iso1_fy", "iso2_fy", "frame_fy", "frame_m", "seat_ay")
TABLE = ROOT / "models" / "mounts" / "rubber-mount.csv"
F_LO, F_HI = 5.0, 300.0          # the table's band
MOUNTS = {                        # name -> line added to both [[isolators]] tables
    "fractional": 'mount = { model = "fractional", tau = "0.34 ms", alpha = 0.3 }',
    "table": 'mount = { model = "table", file = "{table}" }',
    "maxwell": 'mount = { model = "maxwell", branches = [["40 N/mm", "640 N*s/m"], ["60 N/mm", "190 N*s/m"], '
               '["80 N/mm", "64 N*s/m"]] }',
    "hydraulic": 'mount_y = { model = "hydraulic", c_r = "100 N*s/m", A_p = "20 cm^2", C1 = "1.6e-11 m^5/N", '
                 'C2 = "1.6e-10 m^5/N", I_i = "4e6 kg/m^4", R_i = "2e8 N*s/m^5" }',
}


def load(name, folder):
    """kaul2019 as shipped ("kelvin-voigt") or with mount model ``name`` on its isolators."""
    if name == "kelvin-voigt":
        return isoride.load("kaul2019")
    text = (ROOT / "models" / "kaul2019.toml").read_text()
    path = Path(folder) / f"kaul2019-{name}.toml"
    line = MOUNTS[name].replace("{table}", str(TABLE))
    path.write_text(text.replace('angle = "0 deg"\n', f'angle = "0 deg"\n{line}\n'))
    return isoride.load(path)


def parameter_sets(model, B):
    P = np.tile(model.parameter_vector(), (B, 1))
    P[:, model.parameter_names.index(VARIED)] *= np.linspace(0.5, 1.5, B)
    return P


def transfer(model, f, P, route, threads):
    return model.transfer(f, inputs=INPUTS, outputs=OUTPUTS, params=P, route=route, threads=threads)


def measure(models, f, B, threads, rounds) -> dict:
    """Points/s of each model's C route, the fastest of ``rounds``; the models take turns within
    each round, so that a neighbour's load on the shared machine weighs on every row alike."""
    sets = {name: parameter_sets(model, B) for name, model in models.items()}
    best = dict.fromkeys(models, float("inf"))
    for name, model in models.items():
        transfer(model, f, sets[name][:2], "c", threads)         # warm up (C build, caches)
    for _ in range(rounds):
        for name, model in models.items():
            t = time.perf_counter()
            transfer(model, f, sets[name], "c", threads)
            best[name] = min(best[name], time.perf_counter() - t)
    return {name: B * f.size / t for name, t in best.items()}


def accuracy(model, f, P) -> float:
    """Largest |C - solve| over each response's peak |solve| (over frequency), on the sets P."""
    c, ref = transfer(model, f, P, "c", 1), transfer(model, f, P, "solve", 1)
    return float(np.max(np.abs(c - ref) / np.abs(ref).max(axis=1, keepdims=True)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("build/bench/mounts.json"),
                    help="results file (default build/bench/mounts.json)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="B = 100 instead of 1000 (a smoke run)")
    args = ap.parse_args(argv)
    log = lambda s: print(s, flush=True)  # noqa: E731
    load_at_start = os.getloadavg()[0]
    B, N = (100 if args.quick else 1000), 1000
    f = np.geomspace(F_LO, F_HI, N)
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        models = {name: load(name, folder) for name in ("kelvin-voigt", *MOUNTS)}
        log(f"transfer {', '.join(INPUTS)} -> {', '.join(OUTPUTS)}, kaul2019, B={B} x N={N} "
            f"({F_LO:g}-{F_HI:g} Hz), route c")
        for threads in (1, 2):
            pps = measure(models, f, B, threads, args.rounds)
            for name, model in models.items():
                err = accuracy(model, f, parameter_sets(model, 10)) if threads == 1 else None
                axes = len(mounts.frequency_dependent_axes(model))
                rows.append({"mount": name, "threads": threads, "axes": axes, "points_per_s": pps[name],
                             "max_rel_err_vs_solve": err})
                log(f"  {name:<13} {threads}t  {pps[name]:12.4g} points/s  ({axes} frequency-dependent axes)")
    base = {r["threads"]: r["points_per_s"] for r in rows if r["mount"] == "kelvin-voigt"}
    for r in rows:
        r["ratio_vs_kelvin_voigt"] = r["points_per_s"] / base[r["threads"]]
    log(f"\n{'mount':<13} {'threads':>7} {'points/s':>11} {'x kelvin-voigt':>15} {'max rel err':>12}")
    for r in rows:
        err = "" if r["max_rel_err_vs_solve"] is None else f"{r['max_rel_err_vs_solve']:12.2g}"
        log(f"{r['mount']:<13} {r['threads']:>7} {r['points_per_s']:11.4g} {r['ratio_vs_kelvin_voigt']:15.2f} {err}")
    from isoride.core.output import dumps, write_text_atomic

    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(args.out, dumps({"rows": rows, "settings": {
        "model": "kaul2019", "varied": VARIED, "inputs": list(INPUTS), "outputs": list(OUTPUTS),
        "sets": B, "grid": f"geomspace({F_LO:g}, {F_HI:g}, {N}) Hz", "rounds": args.rounds,
        "mounts": {k: v for k, v in MOUNTS.items()}, "table": str(TABLE.relative_to(ROOT)),
        "blas_threads": os.environ["OPENBLAS_NUM_THREADS"], "machine": machine(),
        "cpus": os.cpu_count(), "load_average_at_start": load_at_start}}))
    log(f"wrote {args.out}")


if __name__ == "__main__":
    main()
