"""Layout-study benchmark: designs evaluated per second, batched against a per-design loop,
and the exact-gradient polish against finite differences.

    .venv/bin/python bench/optimize.py [--designs 256] [--loop 32] [--quick] [--out FILE]

``make bench`` runs it after ``bench/run.py`` and writes ``build/bench/optimize.json`` beside
``build/bench/results.json``; ``make bench-update`` writes the committed ``bench/optimize.json``.
Under a minute on the 2-core development machine; ``--quick`` (32 designs, a loop of 4) is a
smoke run of a few seconds plus the polish.

1. A full objective set on the four-isolator layout (kaul2019's [engine] table added): the
   worst engine-order force on the frame over 100 rpm points, the seat's ISO 2631-1 a_v and
   the powertrain's rms pitch acceleration over 400 frequencies, the powertrain mode window.
   ``study.evaluate`` takes the designs as one batch; the loop calls ``model.engine_response``,
   ``model.comfort``, ``model.psd`` and ``model.modal`` once per design.
2. SLSQP from the config's design on the seat a_v over the four isolators' stiffnesses, with
   exact gradients (matrix sensitivities) and with SciPy's finite differences, to the same
   ``ftol``: objective evaluations, gradient evaluations and seconds.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import isoride  # noqa: E402
from machine import machine  # noqa: E402
from isoride.core.config import parse_config, read_toml, resolve_model_path  # noqa: E402
from isoride.model import Model  # noqa: E402
from isoride.studies.optimize import polish  # noqa: E402
from isoride.studies.study import parse_study  # noqa: E402

RPM = np.linspace(1300, 9000, 100)
F = np.geomspace(0.5, 80, 400)


def four_isolator_with_engine():
    raw = read_toml(resolve_model_path("four-isolator"))
    raw["engine"] = read_toml(resolve_model_path("kaul2019"))["engine"]
    return Model(parse_config(raw, "four-isolator + kaul2019 [engine]"))


def full_study(model):
    n = model.topology.n_isolators
    variables = {f"iso{i}_{k}": ["0.5x", "2x"] for i in range(1, n + 1) for k in ("kx", "ky")}
    return parse_study({
        "variables": variables,
        "objectives": [{"quantity": "frame_force", "rpm": [1300, 9000], "points": 100},
                       {"quantity": "seat_av", "speed": "20 m/s", "road": "B", "points": 400},
                       {"quantity": "rms_acc", "dof": "gamma", "speed": "20 m/s", "road": "B", "points": 400}],
        "constraints": [{"quantity": "mode_hz", "mode": 1, "min": "0.5 Hz"}]}, model, "bench")


def per_design(model, P):
    out = np.empty((len(P), 4))
    for k, p in enumerate(P):
        out[k, 0] = model.engine_response(RPM, outputs=["frame_fx", "frame_fy"], params=p).frame_force.max()
        out[k, 1] = model.comfort(20.0, "B", f_hz=F, params=p).total
        out[k, 2] = model.psd(F, 20.0, "B", params=p).rms[model.dofs.index("gamma")]
        out[k, 3] = model.modal(params=p).undamped_hz[0]
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", type=int, default=None, help="designs in the batch (default 256)")
    ap.add_argument("--loop", type=int, default=None, help="designs in the per-design loop (default 32)")
    ap.add_argument("--quick", action="store_true", help="32 designs and a loop of 4 (a smoke run)")
    ap.add_argument("--out", type=Path, default=None,
                    help="results file (`make bench`: build/bench/optimize.json; `make bench-update`: "
                         "bench/optimize.json); default: stdout only")
    args = ap.parse_args(argv)
    args.designs = args.designs or (32 if args.quick else 256)
    args.loop = min(args.loop or (4 if args.quick else 32), args.designs)
    if args.designs < 4 or args.loop < 1:
        ap.error("--designs must be at least 4 and --loop at least 1")
    load_at_start = os.getloadavg()[0]
    model = four_isolator_with_engine()
    s = full_study(model)
    lo, hi = s.bounds()
    X = lo + (hi - lo) * np.random.default_rng(0).random((args.designs, s.n_var))
    s.evaluate(X[:4])                                            # kernels built and warm
    t = time.perf_counter()
    e = s.evaluate(X)
    batched = time.perf_counter() - t
    P = s.params(X[:args.loop])
    t = time.perf_counter()
    ref = per_design(model, P)
    loop = time.perf_counter() - t
    agree = float(np.max(np.abs(ref[:, :3] - e.objectives[:args.loop]) / np.abs(ref[:, :3])))
    result = {"layout": model.topology.name, "variables": s.n_var, "rpm_points": RPM.size,
              "frequencies": F.size, "batched_designs": args.designs, "loop_designs": args.loop,
              "batched_designs_per_s": args.designs / batched, "loop_designs_per_s": args.loop / loop,
              "speedup": (args.designs / batched) / (args.loop / loop), "max_rel_difference": agree}

    kaul = isoride.load("kaul2019")
    ps = parse_study({"variables": {f"iso{i}_{k}": ["0.25x", "4x"] for i in (1, 2) for k in ("kx", "ky")},
                      "objectives": [{"quantity": "seat_av", "speed": "20 m/s", "road": "B", "points": 400}]},
                     kaul, "bench")
    x0 = ps.start()
    runs = {}
    for name, exact in (("exact", True), ("finite_differences", False)):
        t = time.perf_counter()
        x, rec = polish(ps, x0, tol=1e-10, exact=exact)
        runs[name] = {"objective": rec["end"], "start": rec["start"], "iterations": rec["iterations"],
                      "objective_calls": rec["function_calls"], "gradient_calls": rec["gradient_calls"],
                      "seconds": time.perf_counter() - t}
    runs["time_ratio"] = runs["finite_differences"]["seconds"] / runs["exact"]["seconds"]
    result["polish"] = runs
    result["settings"] = {"machine": machine(), "cpus": os.cpu_count(),
                          "load_average_at_start": load_at_start}
    text = json.dumps(result, indent=2)
    print(text)
    if args.out:
        from isoride.core.output import write_text_atomic

        args.out.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(args.out, text + "\n")
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
