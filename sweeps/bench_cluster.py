"""Scale-out throughput on this machine: one process, and a local Dask cluster with 1 and 2
single-threaded worker processes (several host CPU devices in one process are not used: they hung XLA's
CPU runtime here, see afc_jax/distributed.py). Writes
results/cluster/bench_cluster.json and results/cluster/projection.md (a 10^9-placement sweep).

    python sweeps/bench_cluster.py [--num 48]

Spec: three discs in a line with one finger per disc, rim angles on num^3 points (48^3 = 110,592). Every
configuration first runs a warm-up sweep of the same shapes (mu = 0.99, so a different spec), so that
compilation is not timed; the timed sweep is then a fresh output folder. Results are compared bitwise with
the one-process run.
"""

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import RESULTS, ROOT, machine

from afc_jax.sweep import run_sweep


def spec_for(num, mu=1.0):
    spec = json.loads((ROOT / "sweeps" / "specs" / "line3_three_fingers.json").read_text())
    for a in spec["axes"]:
        a["values"]["num"] = num
    for c in spec["scene"]["fingers"] + spec["scene"]["object_contacts"]:
        c["mu"] = mu
    return spec


def timed(spec, out, **kw):
    t0 = time.perf_counter()
    s = run_sweep(spec, out, samples_out=0, **kw)
    return time.perf_counter() - t0, s


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--num", type=int, default=48)
    ap.add_argument("--projection-only", action="store_true", help="rewrite projection.md from bench_cluster.json")
    args = ap.parse_args()
    if args.projection_only:
        return projection(json.loads((RESULTS / "cluster" / "bench_cluster.json").read_text()))
    spec, warm = spec_for(args.num), spec_for(args.num, 0.99)
    P = args.num**3
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        timed(warm, tmp / "w1")
        t, s = timed(spec, tmp / "one")
        rows["1 process, 1 device"] = t
        chunk = s["chunk"]
        (tmp / "spec.json").write_text(json.dumps(spec))
        (tmp / "warm.json").write_text(json.dumps(warm))
        import distributed

        for workers in (1, 2):
            with (
                distributed.LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
                ) as cluster,
                distributed.Client(cluster) as client,
            ):
                timed(warm, tmp / f"wd{workers}", scheduler=client)
                t, _ = timed(spec, tmp / f"dask{workers}", scheduler=client)
                rows[f"Dask, {workers} worker(s)"] = t
        ref = np.load(tmp / "one" / "sweep.npz")
        identical = {}
        for name, d in (("Dask, 1 worker(s)", "dask1"), ("Dask, 2 worker(s)", "dask2")):
            other = np.load(tmp / d / "sweep.npz")
            identical[name] = all(np.array_equal(ref[k], other[k]) for k in ref.files)
    base = rows["1 process, 1 device"]
    table = [
        {
            "configuration": k,
            "seconds": round(v, 2),
            "placements_per_s": round(P / v, 1),
            "speedup": round(base / v, 2),
            "parallel_efficiency": round(base / v / (2 if ("2 " in k) else 1), 2),
            "identical_to_one_process": identical.get(k, True),
        }
        for k, v in rows.items()
    ]
    out = RESULTS / "cluster"
    out.mkdir(parents=True, exist_ok=True)
    result = {
        "machine": machine(),
        "placements": P,
        "chunk": chunk,
        "rows": table,
        "command": "python sweeps/bench_cluster.py",
    }
    (out / "bench_cluster.json").write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))
    projection(result)


def projection(result):
    out = RESULTS / "cluster"
    table, chunk = result["rows"], result["chunk"]
    per_core = max(r["placements_per_s"] for r in table if r["configuration"].startswith("Dask, 1"))
    eff = next(r["parallel_efficiency"] for r in table if r["configuration"] == "Dask, 2 worker(s)")
    bytes_per = 3 + 1 + 1 + 8 + 8 + 1  # first_kind (m = 3), first_kind_all, second_kind, 2 x Q, undecided
    lines = [
        f"# Projection: a 10^9-placement sweep (three discs, three fingers; measured on {result['machine']})",
        "",
        f"Measured: {per_core:,.0f} placements/s per single-threaded Dask worker; 2 workers on this 2-core "
        f"machine ran at a parallel efficiency of {eff:.2f}. Assuming that rate per core and that efficiency "
        "across machines (chunks are independent), the wall time of 10^9 placements is below. The Dask "
        "scheduler spends about 1 ms per task (its documented overhead), so it serves about 1,000 tasks/s: "
        "the chunk must hold at least (total rate / 1,000) placements, which `--memory-mb` sets "
        f"({chunk:,} placements per GB of budget here).",
        "",
        "| machines x cores | wall time | chunks/s with 1 GB chunks | --memory-mb needed |",
        "|---|---|---|---|",
    ]
    for nm, cores in ((1, 2), (10, 16), (100, 16), (1000, 16)):
        rate = per_core * nm * cores * eff
        secs = 1e9 / rate
        tasks = rate / chunk
        need = max(1024, int(1024 * tasks / 1000) + 1)
        wall = f"{secs / 3600:.1f} h" if secs > 3600 else f"{secs / 60:.1f} min"
        lines.append(f"| {nm} x {cores} | {wall} | {tasks:,.0f} | {need:,} |")
    lines += [
        "",
        "The last row needs chunks of ~19 GB per worker process, more memory than a 16-core machine has per "
        "core: there the scheduler, not the compute, sets the pace, and a 10^9 sweep is better run on "
        "~100 machines (about a minute) than on 1,000.",
        "",
        f"Storage: {bytes_per} bytes per placement in the chunk files (m = 3): "
        f"{bytes_per * 1e9 / 1e9:.0f} GB for 10^9, in {1e9 / chunk:,.0f} chunk files of {chunk:,} placements "
        "with the default 1 GB budget (raise `--memory-mb` on bigger machines to cut the file count). "
        "`sweep.npz` (compressed) is smaller, but it is assembled in the memory of the machine that runs "
        "`afc-jax sweep` (about 22 GB for 10^9): beyond ~10^8 placements read the chunk files directly "
        "instead (each is a plain `.npz` of its placements in grid order).",
        "",
        "Where the cost goes: compute, almost all of it the batched simplex of each chunk (placements are "
        "built on the device; results are ~22 bytes each, so I/O and task overhead are small at these "
        "chunk sizes). Random "
        "`samples` sweeps draw all their placements on every task (24 bytes x axes per placement): fine to "
        "~10^7, not for 10^9 samples; grids are indexed lazily and have no such cost.",
    ]
    (out / "projection.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
