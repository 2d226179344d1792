"""Cost growth of a sweep: time per placement as the number of objects m grows (1..6) and as the batch
grows (10^2..10^6), with the per-scene HiGHS loop measured in the same run. Writes
results/scaling/scaling.json, results/scaling/scaling.md and results/scaling/scaling.png (log-log).

    python sweeps/bench_scaling.py [--max-batch 1000000] [--per-m 20000] [--per-m3 5000] [--baseline 40]

Scenes (2D): m unit discs in a line (mu = 1, consecutive discs touching), m + 2 fingers: one per disc and one
more on each end disc, every finger's rim angle drawn at random (a seeded ``samples`` sweep). Times are
in-process ``afc_jax.sweep.run_sweep`` calls: ``cold`` includes tracing and compilation (first call of a
shape), ``warm`` is the same sweep again. The HiGHS loop (tests/highs_oracle.py: numpy matrices and one
``scipy.optimize.linprog(method="highs")`` per program, all 2q(m+1) programs) runs on placements of the
same sweep, rebuilt as full scenes by ``samples.jsonl``. 3D (m = 1..4): m unit spheres in a line, two
fingers on each at random azimuth and elevation, 8-edge pyramids (``--per-m3`` placements per row).
"""

import argparse
import json
import sys
import tempfile
import time


from _common import RESULTS, ROOT, machine

sys.path.insert(0, str(ROOT / "tests"))

from afc_jax import generate as gen  # noqa: E402
from afc_jax.sweep import run_sweep  # noqa: E402
from highs_oracle import oracle  # noqa: E402


def spec_for(m: int, samples: int, seed: int = 0) -> dict:
    s = gen.line_of_discs(m)
    hosts = list(range(m)) + [0, m - 1]
    s["fingers"] = [gen.finger_on_disc(s, o, 90.0) for o in hosts]
    axes = [
        {"name": f"a{f}", "kind": "finger_angle", "finger": f, "values": {"start": 0, "stop": 360, "num": 2}}
        for f in range(len(hosts))
    ]
    return {"scene": s, "axes": axes, "samples": samples, "seed": seed}


def spec3_for(m: int, samples: int, seed: int = 0) -> dict:
    """m unit spheres in a line (consecutive ones touching, mu = 1, 8-edge pyramids), two fingers on each
    at random azimuth and elevation."""
    from bench_workloads import line_of

    s = line_of(m, 3)
    hosts = [i for i in range(m) for _ in range(2)]
    s["fingers"] = [
        {"object": i, "point": [s["objects"][i]["position"][0], 1.0, 0.0], "normal": [0.0, -1.0, 0.0], "mu": 1.0}
        for i in hosts
    ]
    axes = []
    for f in range(len(hosts)):
        axes.append({"name": f"az{f}", "kind": "finger_azimuth", "finger": f,
                     "values": {"start": 0, "stop": 360, "num": 360}})  # fmt: skip
        axes.append({"name": f"el{f}", "kind": "finger_elevation", "finger": f,
                     "values": {"start": -89, "stop": 89, "num": 179}})  # fmt: skip
    return {"scene": s, "axes": axes, "samples": samples, "seed": seed}


def timed(spec, samples_out=0):
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        summary = run_sweep(spec, tmp, samples_out=samples_out)
        wall = time.perf_counter() - t0
        recs = [json.loads(x) for x in open(f"{tmp}/samples.jsonl")] if samples_out else []
    return wall, summary, recs


def highs(recs):
    """Seconds per placement of the HiGHS loop, and agreement "all / robust" (robust: HiGHS verdicts
    unchanged with mu x 0.97 and x 1.03; the robustness re-solves are not timed)."""
    t0 = time.perf_counter()
    refs = [oracle(r["scene"], all_values=True) for r in recs]
    per = (time.perf_counter() - t0) / len(recs)
    agree = robust = agree_robust = 0
    for r, ref in zip(recs, refs):
        v = (ref["first_kind"], ref["second_kind"])
        same = v == (r["first_kind"], r["second_kind"])
        ok = all((o["first_kind"], o["second_kind"]) == v for o in (oracle(r["scene"], 0.97), oracle(r["scene"], 1.03)))
        agree += same
        robust += ok
        agree_robust += same and ok
    return per, f"{agree}/{len(recs)} all, {agree_robust}/{robust} robust"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--max-batch", type=int, default=1_000_000)
    ap.add_argument("--per-m", type=int, default=20_000)
    ap.add_argument("--per-m3", type=int, default=5_000, help="placements per 3D row")
    ap.add_argument("--baseline", type=int, default=40)
    args = ap.parse_args()
    rows_m, rows_b, rows_3 = [], [], []
    for dim, ms, make, per, rows in ((3, range(1, 5), spec3_for, args.per_m3, rows_3),
                                     (2, range(1, 7), spec_for, args.per_m, rows_m)):  # fmt: skip
        for m in ms:
            cold, _, recs = timed(make(m, per), samples_out=args.baseline)
            warm, summary, _ = timed(make(m, per, seed=1))
            t_h, agree = highs(recs)
            rows.append(
                {
                    "m": m,
                    "fingers": 2 * m if dim == 3 else m + 2,
                    "programs_per_placement": (12 if dim == 3 else 6) * (m + 1),
                    "placements": per,
                    "cold_s": round(cold, 3),
                    "warm_s": round(warm, 3),
                    "us_per_placement_warm": round(1e6 * warm / per, 2),
                    "highs_us_per_placement": round(1e6 * t_h, 1),
                    "ratio_warm": round(t_h * per / warm, 1),
                    "agreement_with_highs": agree,
                    "chunk": summary["chunk"],
                    "first_kind_fraction": round(summary["counts"]["first_kind"] / per, 4),
                    "second_kind_fraction": round(summary["counts"]["second_kind"] / per, 4),
                }
            )
            print(rows[-1], flush=True)
    _, _, recs = timed(spec_for(3, 1000, seed=7), samples_out=args.baseline)
    t_h3, _ = highs(recs)
    batch = 100
    while batch <= args.max_batch:
        cold, summary, _ = timed(spec_for(3, batch, seed=2))
        warm, _, _ = timed(spec_for(3, batch, seed=3)) if batch <= 100_000 else (None, None, None)
        best = warm if warm is not None else cold
        rows_b.append(
            {
                "placements": batch,
                "chunk": summary["chunk"],
                "cold_s": round(cold, 3),
                "warm_s": round(warm, 3) if warm is not None else None,
                "us_per_placement": round(1e6 * best / batch, 2),
                "ratio_vs_highs": round(t_h3 * batch / best, 1),
            }
        )
        print(rows_b[-1], flush=True)
        batch *= 10
    out = RESULTS / "scaling"
    out.mkdir(parents=True, exist_ok=True)
    result = {
        "machine": machine(),
        "highs_us_per_placement_m3": round(1e6 * t_h3, 1),
        "by_objects": rows_m,
        "by_batch": rows_b,
        "by_objects_3d": rows_3,
        "command": "python sweeps/bench_scaling.py",
    }
    (out / "scaling.json").write_text(json.dumps(result, indent=1) + "\n")
    md = [
        "| m | fingers | LPs per placement | afc-jax us/placement (warm) | HiGHS us/placement | ratio | agree |",
        "|---|---|---|---|---|---|---|",
    ]
    md += [
        f"| {r['m']} | {r['fingers']} | {r['programs_per_placement']} | {r['us_per_placement_warm']} | "
        f"{r['highs_us_per_placement']} | {r['ratio_warm']}x | {r['agreement_with_highs']} |"
        for r in rows_m
    ]
    md += [
        "",
        "3D: m unit spheres in a line, two fingers on each (random azimuth and elevation), 8-edge pyramids:",
        "",
        "| m | fingers | LPs per placement | afc-jax us/placement (warm) | HiGHS us/placement | ratio | agree |",
        "|---|---|---|---|---|---|---|",
    ]
    md += [
        f"| {r['m']} | {r['fingers']} | {r['programs_per_placement']} | {r['us_per_placement_warm']} | "
        f"{r['highs_us_per_placement']} | {r['ratio_warm']}x | {r['agreement_with_highs']} |"
        for r in rows_3
    ]
    md += [
        "",
        "| placements (m = 3, 5 fingers) | chunk | cold s | warm s | us/placement | ratio vs HiGHS |",
        "|---|---|---|---|---|---|",
    ]
    md += [
        f"| {r['placements']:,} | {r['chunk']} | {r['cold_s']} | {r['warm_s'] if r['warm_s'] is not None else '-'} | "
        f"{r['us_per_placement']} | {r['ratio_vs_highs']}x |"
        for r in rows_b
    ]
    (out / "scaling.md").write_text(f"Machine: {result['machine']}\n\n" + "\n".join(md) + "\n")

    import matplotlib.pyplot as plt  # a script: its own process, headless Agg by default

    fig, (a, b) = plt.subplots(1, 2, figsize=(9.5, 3.8))
    ms = [r["m"] for r in rows_m]
    a.loglog(ms, [r["us_per_placement_warm"] for r in rows_m], "o-", label="afc-jax sweep (warm)")
    a.loglog(ms, [r["highs_us_per_placement"] for r in rows_m], "s--", label="per-scene HiGHS loop")
    m3 = [r["m"] for r in rows_3]
    a.loglog(m3, [r["us_per_placement_warm"] for r in rows_3], "^-", label="afc-jax, 3D spheres (2m fingers)")
    a.loglog(m3, [r["highs_us_per_placement"] for r in rows_3], "v--", label="HiGHS loop, 3D spheres")
    a.set_xticks(ms, [str(x) for x in ms])
    a.set_xlabel("objects m (2D: m + 2 fingers)")
    a.set_ylabel("time per placement (us)")
    a.legend(fontsize=8)
    a.grid(alpha=0.3, which="both")
    bs = [r["placements"] for r in rows_b]
    b.loglog(bs, [r["us_per_placement"] for r in rows_b], "o-", label="afc-jax sweep (m = 3)")
    b.loglog(bs, [1e6 * t_h3] * len(bs), "s--", label="per-scene HiGHS loop")
    b.set_xlabel("placements in the sweep")
    b.legend(fontsize=8)
    b.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(out / "scaling.png", dpi=110)
    print((out / "scaling.md").read_text())


if __name__ == "__main__":
    main()
