"""A 10^6-placement sweep in bounded memory, killed midway and resumed. Writes results/bench_million.json.

    python sweeps/bench_million.py [--num 100] [--kill-at 0.4] [--memory-mb 1024]

Three unit discs in a line, mu = 1, one finger per disc, each rim angle on ``num`` values (num^3
placements; 100^3 = 10^6). Run 1 is ``afc-jax sweep`` killed with SIGKILL once ``kill-at`` of its chunk
files exist; run 2 is the same command, which resumes. Peak RSS of each process is read from
``/usr/bin/time -f %M`` (or the kernel's child rusage where that tool is missing). Checks: run 2 computes
exactly the placements run 1 did not write (nothing twice, nothing lost), and the first, a middle and the
last chunk recomputed in this process are bit-identical to the files on disk.
"""

import argparse
import json
import os
import resource
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import RESULTS, ROOT, machine


def command(spec, out, memory_mb):
    cmd = ["afc-jax", "sweep", str(spec), "--out", str(out), "--quiet", "--memory-mb", str(memory_mb)]
    if shutil.which("/usr/bin/time") or os.path.exists("/usr/bin/time"):
        return ["/usr/bin/time", "-f", "PEAK_RSS_KB %M"] + cmd, True
    return cmd, False


def peak_kb(stderr: str, timed: bool) -> int:
    if timed:
        for line in stderr.splitlines():
            if line.startswith("PEAK_RSS_KB"):
                return int(line.split()[1])
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss  # the largest child so far


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--num", type=int, default=100)
    ap.add_argument("--kill-at", type=float, default=0.4)
    ap.add_argument("--memory-mb", type=float, default=1024)
    args = ap.parse_args()
    spec = json.loads((ROOT / "sweeps" / "specs" / "line3_three_fingers.json").read_text())
    for a in spec["axes"]:
        a["values"]["num"] = args.num
    with tempfile.TemporaryDirectory() as tmp:
        spec_path, out = Path(tmp) / "spec.json", Path(tmp) / "out"
        spec_path.write_text(json.dumps(spec))
        cmd, timed = command(spec_path, out, args.memory_mb)
        t0 = time.perf_counter()
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        total_chunks = None
        while p.poll() is None:
            time.sleep(0.2)
            stamp = out / "spec.json"
            if total_chunks is None and stamp.exists():
                try:
                    total_chunks = -(-(args.num**3) // json.loads(stamp.read_text())["chunk"])
                except (ValueError, KeyError):
                    continue
            if total_chunks and len(list((out / "chunks").glob("chunk_*[0-9].npz"))) >= args.kill_at * total_chunks:
                victims = [p.pid]
                if timed:  # kill the sweep itself, so that /usr/bin/time reports its peak RSS
                    victims = [
                        int(x)
                        for x in subprocess.run(
                            ["pgrep", "-P", str(p.pid)], capture_output=True, text=True
                        ).stdout.split()
                    ] or victims
                for pid in victims:
                    os.kill(pid, signal.SIGKILL)
                break
        _, err1 = p.communicate()
        t1 = time.perf_counter() - t0
        written = len(list((out / "chunks").glob("chunk_*[0-9].npz")))
        leftovers = len(list((out / "chunks").glob("*.tmp.npz")))
        t0 = time.perf_counter()
        r2 = subprocess.run(cmd, capture_output=True, text=True, check=True)
        t2 = time.perf_counter() - t0
        summary = json.loads((out / "sweep.json").read_text())
        chunk = summary["chunk"]
        P = summary["placements"]
        # recompute three chunks in this process and compare with the files
        from afc_jax.sweep import recompute_chunk

        same = []
        for k in (0, total_chunks // 2, total_chunks - 1):
            got = np.load(out / "chunks" / f"chunk_{k:06d}.npz")
            ref = recompute_chunk(spec, k, chunk)
            same.append(all(np.array_equal(got[key], ref[key]) for key in ref))
        data = np.load(out / "sweep.npz")
        result = {
            "machine": machine(),
            "placements": P,
            "chunk": chunk,
            "chunks": total_chunks,
            "run1_killed_after_s": round(t1, 2),
            "run1_killed_by": err1.strip().splitlines()[0] if err1.strip() else "",
            "run1_chunks_written": written,
            "run1_partial_files_left": leftovers,
            "run1_peak_rss_mb": round(peak_kb(err1, timed) / 1024, 1),
            "run2_s": round(t2, 2),
            "run2_peak_rss_mb": round(peak_kb(r2.stderr, timed) / 1024, 1),
            "run2_computed_now": summary["computed_now"],
            "run2_resumed_from_disk": summary["resumed_from_disk"],
            "nothing_twice_nothing_lost": summary["resumed_from_disk"] == min(written * chunk, P)
            and summary["computed_now"] + summary["resumed_from_disk"] == P,
            "recomputed_chunks_identical": same,
            "placements_per_s_run2": summary["placements_per_s_this_run"],
            "first_kind_fraction": round(float(data["first_kind_all"].mean()), 4),
            "second_kind_fraction": round(float(data["second_kind"].mean()), 4),
            "undecided": summary["counts"]["undecided"],
            "command": f"afc-jax sweep SPEC --out DIR --quiet --memory-mb {args.memory_mb} (killed, then again)",
        }
    (RESULTS / "bench_million.json").write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
