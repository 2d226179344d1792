"""The engine on the workloads users bring, against the plain per-scene scipy-HiGHS loop, in one run.

    python sweeps/bench_workloads.py [--only NAME,...] [--baseline 300] [--scale 1.0]

Rows (the same as the engine issue's table): ``line3_check`` (20,000 scenes, three discs in a random chain,
three fingers), ``mixed_check`` (5,168 oracle-style scenes: 2D and 3D, m = 1..4, up to 15 fingers, 8-edge
pyramids), ``mixed3d_check`` (its 3D part), ``discs6_sweep`` (six discs in a line, eight fingers, 20,000
random placements), ``spheres3_sweep`` (three spheres in a line, six fingers, 20,000 random placements),
``line3_grid_sweep`` (``sweeps/specs/line3_three_fingers.json``, 110,592 placements); on shapes
(``--only books_sweep,stacked_sweep --out results/workloads_shapes``): ``books_sweep`` (three 2D boxes in a
row, three fingers anywhere on the books' perimeters, 20,000 random placements) and ``stacked_sweep`` (two
stacked 3D boxes, four fingers at random ray directions, 20,000 random placements).

For each row: the whole ``afc-jax`` process (import, parsing, compilation, solve, output; Python's bytecode
cache on, as in a user's installation) timed cold (empty compilation cache) and warm (the cache the cold run
filled; the median of three runs); the HiGHS loop (tests/highs_oracle.py, numpy matrices and one
``linprog(method="highs")`` call per program, every program of a scene) on a seeded subsample, timed in
three parts, each after one of the warm runs; ratios per scene, the engine's programs per second, verdict
agreement on the subsample, and the flops a scene needs (tableau entries x pivots x 2) against the time it
took; and the time of a process that only imports afc_jax, with the ratio each row would reach without it
and the most a whole process could reach. Check rows also run ``check --verdicts-only`` (warm, median of
three), against the same HiGHS loop and against HiGHS deciding the same q + 1 directions. Writes
``results/workloads/workloads.json`` and ``results/workloads/README.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "sweeps"))

from _common import machine  # noqa: E402
from afc_jax import generate as gen  # noqa: E402
from highs_oracle import oracle  # noqa: E402

OUT = ROOT / "results" / "workloads"
WARM_RUNS = 3  # the warm figure is the median of these (one run moved by up to 25% on this machine)


def line_of(m: int, dim: int) -> dict:
    s = gen.line_of_discs(m)
    if dim == 3:
        for o in s["objects"]:
            o["position"] = o["position"] + [0.0]
            o["inertia"] = [0.4, 0.4, 0.4]
        for c in s["object_contacts"]:
            c["point"], c["normal"] = c["point"] + [0.0], c["normal"] + [0.0]
        s["dim"], s["friction_edges"] = 3, 8
    return s


def sweep_spec(name: str, samples: int) -> dict:
    if name == "discs6_sweep":
        s = line_of(6, 2)
        objs = [0, 1, 2, 3, 4, 5, 0, 5]
        s["fingers"] = [gen.finger_on_disc(s, i, 90.0) for i in objs]
        axes = [
            {"name": f"a{f}", "kind": "finger_angle", "finger": f, "values": {"start": 0, "stop": 360, "num": 360}}
            for f in range(len(objs))
        ]
        return {"scene": s, "axes": axes, "samples": samples, "seed": 1}
    if name == "spheres3_sweep":
        s = line_of(3, 3)
        objs = [0, 0, 1, 1, 2, 2]
        s["fingers"] = [
            {"object": i, "point": [s["objects"][i]["position"][0], 1.0, 0.0], "normal": [0.0, -1.0, 0.0], "mu": 1.0}
            for i in objs
        ]
        axes = []
        for f in range(len(objs)):
            axes.append(
                {
                    "name": f"az{f}",
                    "kind": "finger_azimuth",
                    "finger": f,
                    "values": {"start": 0, "stop": 360, "num": 360},
                }
            )
            axes.append(
                {
                    "name": f"el{f}",
                    "kind": "finger_elevation",
                    "finger": f,
                    "values": {"start": -89, "stop": 89, "num": 179},
                }
            )
        return {"scene": s, "axes": axes, "samples": samples, "seed": 2}
    if name == "books_sweep":
        s = json.loads((ROOT / "examples" / "books_on_a_shelf.json").read_text())
        axes = [
            {"name": f"s{f}", "kind": "finger_perimeter", "finger": f, "values": {"start": 0, "stop": 1, "num": 1000}}
            for f in range(3)
        ]
        return {"scene": s, "axes": axes, "samples": samples, "seed": 3}
    if name == "stacked_sweep":
        s = json.loads((ROOT / "examples" / "stacked_boxes.json").read_text())
        axes = []
        for f in range(4):
            axes.append({"name": f"az{f}", "kind": "finger_azimuth", "finger": f,
                         "values": {"start": 0, "stop": 360, "num": 360}})  # fmt: skip
            axes.append({"name": f"el{f}", "kind": "finger_elevation", "finger": f,
                         "values": {"start": -89, "stop": 89, "num": 179}})  # fmt: skip
        return {"scene": s, "axes": axes, "samples": samples, "seed": 4}
    return json.loads((ROOT / "sweeps" / "specs" / "line3_three_fingers.json").read_text())


def check_scenes(name: str, count: int) -> list[dict]:
    if name == "line3_check":
        rng = np.random.default_rng(0)
        return [gen.random_scene(rng, 2, 3, 3, mu=float(rng.uniform(0.3, 1.2))) for _ in range(count)]
    scenes = gen.random_scenes(count, seed=2024)
    return [s for s in scenes if s["dim"] == 3] if name == "mixed3d_check" else scenes


def run(cmd: list[str], cache: str, stdout=subprocess.DEVNULL) -> float:
    # Python's default: bytecode cached, here beside the compilation cache (not in the checkout). Where
    # PYTHONDONTWRITEBYTECODE is set (it is on the machines of results/), every process would compile
    # afc_jax's sources again (about 0.1 s), which a user's installation does once.
    env = dict(os.environ, AFC_JAX_CACHE_DIR=cache, PYTHONPYCACHEPREFIX=str(Path(cache).parent / "pycache"))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=stdout, env=env)
    return time.perf_counter() - t0


def start_seconds(tmp: Path) -> float:
    """The median time of a process that only imports ``afc_jax.cli`` (Python, JAX and afc_jax) and ends as
    the CLI does (``os._exit``: a normal interpreter exit after importing JAX costs another 0.1-0.2 s): a
    part of every row's whole-process time that no engine work removes."""
    cache = str(tmp / "start-cache")
    code = "import os, afc_jax.cli; os._exit(0)"
    return float(np.median([run([sys.executable, "-c", code], cache) for _ in range(5)]))


def flops_per_scene(s: dict) -> float:
    """Tableau entries x pivots x 2 flops, summed over programs: the dual engine's tableau of R + 1 rows
    and N + 2q + R columns, about R pivots per program (measured: 12.5 for R = 12 and 18)."""
    d = s["dim"]
    q, c, h = (3, 2, 2) if d == 2 else (6, 3, s.get("friction_edges", 8))
    m, n, r = len(s["objects"]), len(s["fingers"]), len(s["object_contacts"])
    N = (n + r) * h
    R1, R2 = q + c * r, q * m
    return 2 * q * (m * (R1 + 1) * (N + 2 * q + R1) * R1 + (R2 + 1) * (N + 2 * q + R2) * R2) * 2


class Highs:
    """The HiGHS loop on a seeded subsample of ``scenes``, timed in ``WARM_RUNS`` parts, each right after
    one warm afc-jax run (:meth:`run_part`), so that both are timed over the same minutes of a machine whose
    speed drifts (on the 2-core VM of ``results/`` the loop's rate moved by up to 1.7x between runs of this
    script minutes apart)."""

    def __init__(self, scenes: list[dict], baseline: int, *, all_values: bool = True, spanning: bool = False):
        self.scenes = scenes
        self.kw = {"all_values": all_values, "spanning": spanning}
        self.pick = np.random.default_rng(5).choice(len(scenes), min(baseline, len(scenes)), replace=False)
        self.parts = np.array_split(np.arange(len(self.pick)), WARM_RUNS)
        self.ref: dict[int, dict] = {}
        self.seconds = 0.0

    def run_part(self, k: int) -> None:
        t0 = time.perf_counter()
        for j in self.parts[k]:
            self.ref[int(j)] = oracle(self.scenes[self.pick[j]], **self.kw)
        self.seconds += time.perf_counter() - t0

    def answers(self) -> list[dict]:
        return [self.ref[j] for j in range(len(self.pick))]

    def rate(self) -> float:
        return len(self.pick) / self.seconds


def bench(name: str, scale: float, baseline: int, tmp: Path, start: float) -> dict:
    sizes = {
        "line3_check": 20000,
        "mixed_check": 5168,
        "mixed3d_check": 5168,
        "discs6_sweep": 20000,
        "spheres3_sweep": 20000,
        "line3_grid_sweep": 110592,
        "books_sweep": 20000,
        "stacked_sweep": 20000,
    }
    count = max(100, int(sizes[name] * scale))
    work = tmp / name
    work.mkdir()
    cache = str(work / "cache")
    if name.endswith("_check"):
        scenes = check_scenes(name, count)
        count = len(scenes)
        path = work / "scenes.jsonl"
        path.write_text("".join(json.dumps(s) + "\n" for s in scenes))
        cmd = ["afc-jax", "check", "--json", "--quiet", "--no-distance", str(path)]  # verdicts and Q, as HiGHS
        cold = run(cmd, cache)
        highs = Highs(scenes, baseline)
        # HiGHS giving what check gives (verdicts and Q): a program stops at its first infeasible direction
        highs_stop = Highs(scenes, baseline, all_values=False)
        times = []
        for k in range(WARM_RUNS):
            with open(work / "out.jsonl", "w") as f:
                times.append(run(cmd, cache, stdout=f))
            highs.run_part(k)
            highs_stop.run_part(k)
        warm = float(np.median(times))
        ours = [json.loads(x) for x in (work / "out.jsonl").read_text().splitlines()]
        keys = [_key(r) for r in ours]
        solve_s = None
        verdicts = verdicts_only(path, cache, scenes, baseline, work)
    else:
        spec = sweep_spec(name, count)
        path = work / "spec.json"
        path.write_text(json.dumps(spec))
        n_samples = min(baseline, count)
        cold = run(["afc-jax", "sweep", str(path), "--out", str(work / "cold"), "--quiet", "--samples", "0"], cache)
        times, solves = [], []
        for k in range(WARM_RUNS):  # each into a fresh folder (a sweep resumes from its folder's chunks)
            out = work / f"warm{k}"
            samples = str(n_samples if k == 0 else 0)
            cmd = ["afc-jax", "sweep", str(path), "--out", str(out), "--quiet", "--samples", samples]
            times.append(run(cmd, cache))
            summary = json.loads((out / "sweep.json").read_text())
            solves.append(summary["seconds_this_run"])
            if k == 0:  # the sampled placements, which the HiGHS loop solves
                recs = [json.loads(x) for x in (work / "warm0" / "samples.jsonl").read_text().splitlines()]
                scenes = [r["scene"] for r in recs]
                keys = [_key(r) for r in recs]
                highs = Highs(scenes, baseline)
                highs_stop = Highs(scenes, baseline, all_values=False)  # what a sweep gives (verdicts and Q)
            highs.run_part(k)
            highs_stop.run_part(k)
        warm, solve_s = float(np.median(times)), float(np.median(solves))
        count = summary["placements"]
        verdicts = verdicts_only(path, cache, scenes, baseline, work, sweep_samples=n_samples)
    pick, ref = highs.pick, highs.answers()
    agree = sum(_key(o) == keys[k] for o, k in zip(ref, pick))
    highs_rate = highs.rate()
    programs = float(np.mean([2 * (3 if s["dim"] == 2 else 6) * (len(s["objects"]) + 1) for s in scenes]))
    flops = float(np.mean([flops_per_scene(s) for s in scenes]))
    row = {
        "workload": name,
        "scenes": count,
        "programs_per_scene": round(programs, 1),
        "afc_jax_cold_s": round(cold, 2),
        "afc_jax_warm_s": round(warm, 2),
        "afc_jax_warm_runs_s": [round(x, 3) for x in times],  # the spread: this VM's speed moves by 10-25%
        "afc_jax_scenes_per_s_warm": round(count / warm, 1),
        "afc_jax_scenes_per_s_cold": round(count / cold, 1),
        "afc_jax_programs_per_s_warm": round(count * programs / warm, 0),
        "highs_loop_scenes": len(pick),
        "highs_loop_scenes_per_s": round(highs_rate, 2),
        "ratio_warm": round(count / warm / highs_rate, 1),
        "ratio_cold": round(count / cold / highs_rate, 1),
        "agreement": f"{agree}/{len(pick)}",
        "flops_per_scene_estimate": round(flops, 0),
        "gflops_implied_warm": round(flops * count / warm / 1e9, 2),
        "process_start_s": round(start, 3),
        # the ratio without the import, and the most a whole process could reach if nothing but it took time
        "ratio_after_start": round(count / max(warm - start, 1e-9) / highs_rate, 1),
        "ratio_ceiling_start_alone": round(count / start / highs_rate, 1),
    }
    if solve_s:
        row["sweep_solve_s"] = solve_s
        row["ratio_solve_only"] = round(count / solve_s / highs_rate, 1)
    row["highs_stopping_loop_scenes_per_s"] = round(highs_stop.rate(), 2)
    row["ratio_warm_vs_highs_stopping"] = round(count / warm / highs_stop.rate(), 1)
    if verdicts:
        v_warm, v_keys, v_highs = verdicts
        row["verdicts_only_warm_s"] = round(v_warm, 2)
        row["verdicts_only_scenes_per_s"] = round(count / v_warm, 1)
        row["ratio_verdicts_only"] = round(count / v_warm / highs_rate, 1)  # against the same loop (and Q)
        row["highs_verdicts_loop_scenes_per_s"] = round(v_highs.rate(), 2)
        row["ratio_verdicts_only_vs_highs_verdicts"] = round(count / v_warm / v_highs.rate(), 1)
        same = sum(tuple(map(_key, (ref[j], v_highs.ref[j]))) == (v_keys[k],) * 2 for j, k in enumerate(pick))
        row["agreement_verdicts_only"] = f"{same}/{len(pick)}"
    return row


def _key(r: dict) -> tuple:
    """``(first kind, per object, second kind)`` of an oracle answer or a ``check --json`` record."""
    if isinstance(r["first_kind"], dict):
        return r["first_kind"]["holds"], tuple(r["first_kind"]["per_object"]), r["second_kind"]["holds"]
    return r["first_kind"], tuple(r["per_object"]), r["second_kind"]


def verdicts_only(path: Path, cache: str, scenes: list[dict], baseline: int, work: Path, sweep_samples=None):
    """``check --verdicts-only`` of a check row's file, or ``sweep --verdicts-only`` of a sweep row's spec
    (``sweep_samples``: its first warm run writes the row's seeded samples, whose verdicts are compared),
    warm: after a first run that compiles, median of ``WARM_RUNS``; and HiGHS deciding the same subsample
    from the same q + 1 directions, each program stopping at its first infeasible one, timed in parts after
    each run. Returns (seconds, the verdicts of every scene, that loop)."""

    def cmd(k):  # warm run k, or the first run (None); and the file its stdout goes to
        if sweep_samples is None:
            return ["afc-jax", "check", "--json", "--quiet", "--verdicts-only", str(path)], work / "verdicts.jsonl"
        out, samples = (work / "vcold", 0) if k is None else (work / f"verdicts{k}", sweep_samples if k == 0 else 0)
        argv = ["afc-jax", "sweep", str(path), "--out", str(out), "--quiet", "--samples", str(samples)]
        return argv + ["--verdicts-only"], os.devnull

    highs = Highs(scenes, baseline, spanning=True, all_values=False)
    run(cmd(None)[0], cache)  # compiles its shapes (other programs than the row's)
    times = []
    for k in range(WARM_RUNS):
        argv, out = cmd(k)
        with open(out, "w") as f:
            times.append(run(argv, cache, stdout=f))
        highs.run_part(k)
    answers = work / ("verdicts.jsonl" if sweep_samples is None else "verdicts0/samples.jsonl")
    return float(np.median(times)), [_key(json.loads(x)) for x in answers.read_text().splitlines()], highs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--only", default="line3_check,mixed_check,mixed3d_check,discs6_sweep,spheres3_sweep,line3_grid_sweep"
    )
    ap.add_argument("--baseline", type=int, default=300, help="scenes per row timed through the HiGHS loop")
    ap.add_argument("--scale", type=float, default=1.0, help="fraction of each row's size (for a quick look)")
    ap.add_argument("--out", type=Path, default=OUT)
    a = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        start = start_seconds(Path(tmp))
        for name in a.only.split(","):
            row = bench(name, a.scale, a.baseline, Path(tmp), start)
            print(json.dumps(row), flush=True)
            rows.append(row)
    a.out.mkdir(parents=True, exist_ok=True)
    result = {
        "machine": machine(),
        "command": "python sweeps/bench_workloads.py " + " ".join(argv or sys.argv[1:]),
        "rows": rows,
    }
    (a.out / "workloads.json").write_text(json.dumps(result, indent=1) + "\n")
    lines = [
        "# The engine on users' workloads",
        "",
        f"Machine: {result['machine']}. Command: `{result['command']}`.",
        "Whole `afc-jax` process, warm compilation cache (median of three runs; cold in brackets); the HiGHS "
        "loop in the same run, timed in three parts, one after each warm run.",
        "",
        "| workload | scenes | afc-jax scenes/s | HiGHS scenes/s | ratio warm (cold) | programs/s | agreement | "
        "GFLOP/s implied | ratio after the import | ceiling (the import alone) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['workload']} | {r['scenes']} | {r['afc_jax_scenes_per_s_warm']} | "
            f"{r['highs_loop_scenes_per_s']} | {r['ratio_warm']}x ({r['ratio_cold']}x) | "
            f"{int(r['afc_jax_programs_per_s_warm'])} | {r['agreement']} | {r['gflops_implied_warm']} | "
            f"{r['ratio_after_start']}x | {r['ratio_ceiling_start_alone']}x |"
        )
    verdict_rows = [r for r in rows if "ratio_verdicts_only" in r]
    check_rows = [r for r in rows if "ratio_warm_vs_highs_stopping" in r]
    if check_rows:
        lines += [
            "",
            "The HiGHS loop above solves every program of a scene, as the engine issue's table did. Giving what "
            "`check --no-distance` and a sweep give (verdicts and Q) needs less: where a program (an object's, or "
            "the group's) has an infeasible direction its verdict is known and its Q is 0, so it may stop there, "
            "as the engine does. HiGHS doing the same, on the same subsample:",
            "",
            "| workload | HiGHS stopping, scenes/s | afc-jax ratio to it |",
            "|---|---|---|",
        ]
        for r in check_rows:
            lines.append(
                f"| {r['workload']} | {r['highs_stopping_loop_scenes_per_s']} | {r['ratio_warm_vs_highs_stopping']}x |"
            )
    if verdict_rows:
        lines += [
            "",
            "Verdicts only (`afc-jax check --json --quiet --verdicts-only`, `afc-jax sweep ... --verdicts-only`: "
            "q + 1 spanning directions per program, no Q, warm, median of three runs), against the HiGHS loop "
            "above and against HiGHS deciding the same q + 1 directions (each program stopping at its first "
            "infeasible one); agreement: both HiGHS loops give its verdicts.",
            "",
            "| workload | afc-jax scenes/s | ratio to the loop above | HiGHS verdicts scenes/s | ratio to it | "
            "agreement |",
            "|---|---|---|---|---|---|",
        ]
        for r in verdict_rows:
            lines.append(
                f"| {r['workload']} | {r['verdicts_only_scenes_per_s']} | {r['ratio_verdicts_only']}x | "
                f"{r['highs_verdicts_loop_scenes_per_s']} | {r['ratio_verdicts_only_vs_highs_verdicts']}x | "
                f"{r['agreement_verdicts_only']} |"
            )
    lines += [
        "",
        "GFLOP/s implied: the flops a scene needs by the estimate (tableau entries x about R pivots x 2 per "
        "program) times scenes per second; a 2-core CPU peaks near 40 GFLOP/s in float64, so the gap to the "
        "machine's limit is the ratio of the two.",
        "",
        "The import: a process that only imports `afc_jax.cli` (Python, JAX, afc_jax) and ends as the CLI does "
        "(`os._exit`) took "
        f"{rows[0]['process_start_s']} s (median of five). *Ratio after the import*: the warm ratio with that "
        "time taken off the afc-jax process; *ceiling*: the ratio a whole process would reach if nothing but the "
        "import took time.",
        "",
    ]
    (a.out / "README.md").write_text("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
