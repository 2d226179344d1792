"""Command line: ``afc-jax check FILE...``, ``afc-jax sweep SPEC``, ``afc-jax optimise SCENE``.

Exit status: 0 when every scene was answered, 1 when any scene had an error, 2 for a usage error or a
file that cannot be read (the other files are still answered).
"""

from __future__ import annotations

import argparse
import sys


def _fmt_q(x: float | None) -> str:
    return "-" if x is None else f"{x:.3g}" if x > 0 else "0"


def _yn(v) -> str:
    return "?" if v is None else ("yes" if v else "no")


def _table_row(rec: dict, width: int) -> str:
    head = f"{rec['file']}:{rec['index']}"
    if "error" in rec:
        return f"{head:<{width}} ERROR  {rec['error']}"
    fk, sk = rec["first_kind"], rec["second_kind"]
    per = "".join("?" if v is None else ("+" if v else "-") for v in fk["per_object"])
    nec = rec["necessary"]
    nec_ok = "ok" if nec["second_kind_fingers"]["holds"] and nec["second_kind_rank_DB"]["holds"] else "fails"
    return (
        f"{head:<{width}} {rec['dim']}D {rec['m']:>2} {rec['n']:>3} {rec['r']:>3}  {_yn(fk['holds']):<4}"
        f" {per:<8} {_fmt_q(fk['quality']):>9}  {_yn(sk['holds']):<4} {_fmt_q(sk['quality']):>9}"
        f"  {rec['rank_DB']:>3} {rec['rank_DO']:>3}  {nec_ok}"
    )


def table_header(width: int) -> str:
    return f"{'scene':<{width}} dim  m   n   r  1st  objects   Q_first  2nd   Q_second  rkB rkO  2nd-kind counts"


WRITE_BLOCK = 1024  # lines per write of check's output
THREADS_HELP = "chunks solved side by side (default: the CPU cores, up to 8; 1 on a GPU)"


def cmd_check(args) -> int:
    import gc

    from .analysis import Analyser

    if _invalid("check", [("--threads", args.threads is None or args.threads >= 1,
                            f"must be a positive integer, got {args.threads}"),
                          ("--details", not (args.details and args.verdicts_only),
                           "the per-direction values need Q: leave out --verdicts-only")]):  # fmt: skip
        return 2
    bar = None
    if not args.quiet and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(unit="scene", file=sys.stderr, desc="afc-jax check", delay=1.0)
    analyser = Analyser(
        progress=bar.update if bar else None,
        details=args.details,
        distances=not (args.no_distance or args.verdicts_only),
        threads=args.threads,
        quality=not args.verdicts_only,
    )
    # One bounded pass that makes few reference cycles, holding every scene and row: the collector, which
    # scans them again and again, cost 10% of the reading and a third of the rows' conversion (20,000 scenes).
    was_enabled = gc.isenabled()  # main() may be called from a program that set the collector itself
    gc.disable()
    try:
        return _check(args, analyser, bar)
    finally:
        if was_enabled:
            gc.enable()


def _check(args, analyser, bar) -> int:
    """``check``'s read, analysis and report (``cmd_check`` has set up the analyser and progress bar)."""
    from .analysis import report
    from .io import FileError, dumps, open_scene_file

    records, file_errors, files = [], [], []
    for path in args.files:
        try:
            files.append(open_scene_file(path))
        except FileError as e:
            file_errors.append(str(e))
            print(f"afc-jax: {e}", file=sys.stderr)
    # the shapes the scenes' sizes call for start loading now, beside the validation (Analyser.anticipate)
    analyser.anticipate([size for f in files for size in f.sizes()])
    for f in files:
        try:
            for rec in f.records():
                records.append(rec)
                if rec.scene is not None:
                    analyser.add(rec.scene)
                else:
                    analyser.skip()
        except FileError as e:
            file_errors.append(str(e))
            print(f"afc-jax: {e}", file=sys.stderr)
    try:
        rows = iter(analyser.finish())
    finally:
        if bar is not None:
            bar.close()
    # written a block of lines at a time: with an unbuffered stdout (PYTHONUNBUFFERED, common in containers)
    # a write per row cost 0.12 s for 20,000 rows, 0.03 s buffered
    out, lines = sys.stdout, []
    if not args.json:
        width = max([len(f"{r.file}:{r.index}") for r in records] + [5])
        lines.append(table_header(width))
    n_err = 0
    for r in records:
        rec = {"file": r.file, "index": r.index}
        if r.error is not None:
            rec["error"] = r.error
            n_err += 1
        else:
            rec.update(report(r.scene, next(rows), details=args.details))
        lines.append(dumps(rec) if args.json else _table_row(rec, width))
        if len(lines) >= WRITE_BLOCK:
            out.write("\n".join(lines) + "\n")
            lines.clear()
    if lines:
        out.write("\n".join(lines) + "\n")
    if file_errors:
        return 2
    return 1 if n_err else 0


def cmd_sweep(args) -> int:
    import json as _json
    from concurrent.futures import ThreadPoolExecutor
    from pathlib import Path

    from ._store import StoreBusy
    from .io import absolute_files
    from .plot import draw_scene
    from .sweep import SpecError, check_size, count_placements, load_spec, run_sweep

    if _invalid(
        "sweep",
        [
            ("--memory-mb", args.memory_mb > 0 and _finite(args.memory_mb), "must be a positive number"),
            ("--samples", args.samples >= 0, f"must be an integer >= 0, got {args.samples}"),
            ("--threads", args.threads is None or args.threads >= 1, f"must be a positive integer, got {args.threads}"),
        ],
    ):
        return 2

    try:
        with open(args.spec, "rb") as fh:
            spec = _json.loads(fh.read().decode("utf-8-sig"))
        spec = absolute_files(spec, Path(args.spec).parent)
        if args.margin:
            spec = {**spec, "margin": True}
        if args.verdicts_only:
            spec = {**spec, "verdicts_only": True}
        scene, geo, axes, samples, _ = load_spec(spec)
        check_size(scene, count_placements(axes, samples), args.yes)
    except (OSError, ValueError) as e:
        print(f"afc-jax sweep: {args.spec}: {e}", file=sys.stderr)
        return 2
    at = {}
    for item in args.slice or []:
        name, _, value = item.partition("=")
        try:
            at[name] = float(value)
        except ValueError:
            print(f"afc-jax sweep: --slice {item!r}: expected NAME=VALUE with a number", file=sys.stderr)
            return 2
        if name not in [a.name for a in axes[2:]] or len(axes) < 3:
            print(
                f"afc-jax sweep: --slice {item!r}: {name!r} is not an axis after the first two of the spec",
                file=sys.stderr,
            )
            return 2
    total = count_placements(axes, samples)
    bar = None
    if not args.quiet and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=None if args.adaptive else total, unit="placement", file=sys.stderr, desc="afc-jax sweep")
    # the base scene's picture (and matplotlib's import) drawn beside the solve, which releases the GIL (0.85 s
    # of a 7.7 s sweep of six discs when drawn after it), and written once the sweep has run
    pool = ThreadPoolExecutor(1, thread_name_prefix="afc-jax-picture")
    picture = pool.submit(_png, draw_scene, spec["scene"], title="base scene of the sweep")
    pool.shutdown(wait=False)
    try:
        summary = run_sweep(
            spec,
            args.out,
            memory_mb=args.memory_mb,
            samples_out=args.samples,
            progress=bar.update if bar else None,
            scheduler=args.scheduler,
            confirm=args.yes,
            adaptive=args.adaptive,
            polish=args.adaptive_polish,
            threads=args.threads,
        )
    except (SpecError, StoreBusy, RuntimeError, OSError) as e:
        print(f"afc-jax sweep: {e}", file=sys.stderr)
        return 2
    finally:
        if bar is not None:
            bar.close()
    Path(args.out, "scene.png").write_bytes(picture.result())
    if samples is not None and summary.get("estimates"):
        from .plot import sample_marginals

        sample_marginals(summary, f"{args.out}/marginals.png")
    if samples is None:
        from .plot import heatmap, margin_map, marginals, tolerance_map

        marginals(f"{args.out}/sweep.npz", f"{args.out}/marginals.png")
        if len(summary["shape"]) >= 2:
            for kind in ("first", "second"):
                heatmap(f"{args.out}/sweep.npz", kind, f"{args.out}/heatmap_{kind}.png", at=at)
                if geo.margins:
                    margin_map(f"{args.out}/sweep.npz", kind, f"{args.out}/margin_{kind}.png", at=at)
                if summary.get("tolerance"):
                    tolerance_map(f"{args.out}/sweep.npz", kind, f"{args.out}/tolerance_{kind}.png", at=at)
    print(
        _json.dumps(
            {
                k: summary[k]
                for k in (
                    "placements",
                    "shape",
                    "computed_now",
                    "resumed_from_disk",
                    "seconds_this_run",
                    "placements_per_s_this_run",
                    "counts",
                )
            }
        )
    )
    return 0


def cmd_optimise(args) -> int:
    import json as _json
    from pathlib import Path

    from ._scene import SceneError
    from .io import absolute_files
    from .optimise import optimise
    from .plot import convergence, draw_scene

    if _invalid(
        "optimise",
        [
            ("--fingers", args.fingers >= 1, f"must be a positive number of fingers, got {args.fingers}"),
            ("--starts", args.starts >= 1, f"must be a positive integer, got {args.starts}"),
            ("--steps", args.steps >= 1, f"must be a positive integer, got {args.steps}"),
            ("--lr", args.lr > 0 and _finite(args.lr), f"must be a positive number, got {args.lr}"),
            ("--mu", args.mu is None or (args.mu >= 0 and _finite(args.mu)), f"mu must be >= 0, got {args.mu}"),
            ("--seed", args.seed >= 0, f"must be an integer >= 0, got {args.seed}"),
        ],
    ):
        return 2

    try:
        scene = _json.loads(Path(args.scene).read_bytes().decode("utf-8-sig"))
        if not isinstance(scene, dict):
            raise ValueError("expected one scene (a JSON object)")
        scene = absolute_files(scene, Path(args.scene).parent)
    except (OSError, ValueError) as e:
        print(f"afc-jax optimise: {args.scene}: {e}", file=sys.stderr)
        return 2
    try:
        result = optimise(
            scene, args.fingers, args.kind, starts=args.starts, steps=args.steps, seed=args.seed, lr=args.lr,
            mu=args.mu, loss=args.loss,
        )  # fmt: skip
    except SceneError as e:
        print(f"afc-jax optimise: {args.scene}: {e}", file=sys.stderr)
        return 2
    except ValueError as e:
        print(f"afc-jax optimise: {e}", file=sys.stderr)
        return 2
    d = Path(args.out)
    d.mkdir(parents=True, exist_ok=True)
    out = result.to_json()
    best = out.pop("best")
    out["scene"] = str(args.scene)
    (d / "result.json").write_text(_json.dumps(out, indent=1) + "\n")
    convergence(out, d / "convergence.png")
    if best is None:
        (d / "best.json").unlink(missing_ok=True)
        print(
            f"afc-jax optimise: no placement of {args.fingers} finger(s) with the {args.kind} kind of AFC was "
            f"found in {args.starts} starts x {args.steps} steps; see {d / 'result.json'}",
            file=sys.stderr,
        )
        return 1
    (d / "best.json").write_text(_json.dumps(best, indent=1) + "\n")
    draw_scene(
        best, d / "grasp.png", title=f"best of {args.starts} starts: {args.kind} kind, Q = {out['best_quality']:.3g}"
    )
    print(
        _json.dumps(
            {
                k: out[k]
                for k in (
                    "kind",
                    "fingers",
                    "starts",
                    "successes",
                    "success_rate",
                    "best_quality",
                    "best_first_kind",
                    "best_second_kind",
                    "search_s",
                    "total_s",
                )
            }
        )
    )
    return 0


def _png(draw, *args, **kwargs) -> bytes:
    """The PNG a ``plot`` function ``draw(*args, out_png, **kwargs)`` writes, as bytes."""
    import io

    buf = io.BytesIO()
    draw(*args, buf, **kwargs)
    return buf.getvalue()


def _configure_process() -> None:
    """The CLI owns its process: float64 everywhere, JAX's persistent compilation cache, and warnings
    (a chunk file recomputed, ...) printed as one line each."""
    import warnings

    import jax

    from ._config import enable_compilation_cache

    jax.config.update("jax_enable_x64", True)
    enable_compilation_cache()
    warnings.formatwarning = lambda message, category, *args, **kwargs: f"afc-jax: warning: {message}\n"


def _invalid(command: str, checks: list[tuple[str, bool, str]]) -> int:
    """Validate CLI values up front: print the first failing one and return 2, else 0."""
    for flag, ok, what in checks:
        if not ok:
            print(f"afc-jax {command}: {flag}: {what}", file=sys.stderr)
            return 2
    return 0


def _finite(x: int | float) -> bool:
    return x == x and abs(x) != float("inf")


CHECK_EPILOG = """\
table columns:
  scene            FILE:INDEX (index of the scene in its file, from 0)
  dim m n r        dimension, objects, fingers, object contacts
  1st              first kind of AFC: yes, no, or ? (undecided: an LP did not converge)
  objects          first kind per object: + holds, - fails, ? undecided
  Q_first          quality of the first kind, min over objects of 1 / max_e z(e) (scene units; 0 if it
                   fails; - with --verdicts-only, whose JSON has null qualities)
  2nd, Q_second    second kind of AFC and its quality
  rkB rkO          rank of D_B and of D_O
  2nd-kind counts  ok when the counting conditions of the second kind hold (eqs 18-20), else fails
--json gives one object per scene with these fields and more (quality_unitless, the counting conditions
of eqs 16-20). Input: .json (one scene, or a list), .jsonl (one scene per line), - (JSONL on stdin).
exit status: 0 all answered, 1 some scene had an error, 2 a file could not be read or bad usage."""

SWEEP_EPILOG = """\
SPEC.json:
  {"scene": {...a scene; every object needs "radius"...},
   "axes": [{"name": "a0", "kind": "finger_angle", "finger": 0, "values": {"start": 0, "stop": 360, "num": 72}},
            {"name": "y2", "kind": "object_position", "object": 2, "direction": [0, 1], "values": [0.0, 0.1]},
            {"name": "mu", "kind": "mu", "values": [0.5, 1.0]}],
   "samples": null, "seed": 0}
  axis kinds: finger_angle (2D, degrees), finger_azimuth / finger_elevation (3D, degrees): the finger where
  the ray from its object's mass centre leaves the surface (any shape); finger_perimeter (2D, fraction of the
  perimeter), finger_site (surface sample number, "sites": count), finger_object (object index),
  object_position (length along "direction"; its fingers and object contacts follow), mu.
  "values": a list, or {"start", "stop", "num", "endpoint"} (endpoint defaults to false for the periodic
  finger_angle, finger_azimuth and finger_perimeter). The grid is the Cartesian product of the axes;
  "samples": N draws N seeded random placements instead. Unknown keys are errors.
DIR gets: sweep.npz (first_kind, first_kind_all, second_kind, quality_first, quality_second, margin_first,
margin_second, undecided, axis_<name>; no quality with "verdicts_only": true, whose heat maps show where
each kind holds), sweep.json, scene.png, samples.jsonl, heat maps, margin maps and marginals. An
interrupted sweep resumes
from its verified chunks when the same command is run again; one process writes DIR at a time."""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="afc-jax", description="Active force closure of multiple objects (Harada & Kaneko 2002), batched in JAX."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    raw = argparse.RawDescriptionHelpFormatter
    p = sub.add_parser(
        "check",
        help="first- and second-kind AFC verdicts for every scene of .json/.jsonl files",
        epilog=CHECK_EPILOG,
        formatter_class=raw,
    )
    p.add_argument("files", nargs="+", metavar="FILE", help=".json (one scene), .jsonl (one per line), - (stdin)")
    p.add_argument("--json", action="store_true", help="one JSON object per scene on stdout (default: a table)")
    p.add_argument("--details", action="store_true", help="also report every z(e) and the LP pivot count")
    p.add_argument(
        "--no-distance",
        action="store_true",
        help="leave out each kind's distance to AFC and signed margin (about 2x faster on scenes that fail)",
    )
    p.add_argument(
        "--verdicts-only",
        action="store_true",
        help="verdicts without Q or distances (q + 1 programs per object instead of 2q: faster where AFC holds)",
    )
    p.add_argument("--threads", type=int, default=None, help=THREADS_HELP)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p = sub.add_parser(
        "sweep",
        help="verdicts over a grid (or random sample) of finger placements",
        epilog=SWEEP_EPILOG,
        formatter_class=raw,
    )
    p.add_argument("spec", metavar="SPEC.json")
    p.add_argument(
        "--out", required=True, metavar="DIR", help="output folder (chunks, sweep.npz, sweep.json, heat maps)"
    )
    p.add_argument("--memory-mb", type=float, default=1024, help="memory budget that sets the chunk size")
    p.add_argument("--threads", type=int, default=None, help=THREADS_HELP)
    p.add_argument("--samples", type=int, default=1000, help="placements written to DIR/samples.jsonl")
    p.add_argument(
        "--slice",
        action="append",
        metavar="NAME=VALUE",
        help="heat maps of a grid with more than two axes: fix axis NAME at the grid value nearest "
        "VALUE (repeatable); axes not fixed are reduced by the maximum (default)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="run the chunks on a Dask distributed cluster (e.g. tcp://host:8786); DIR must be shared",
    )
    p.add_argument("--yes", action="store_true", help="run a sweep beyond the size limit (10^8 placements, 20 GB)")
    p.add_argument(
        "--adaptive",
        action="store_true",
        help="grids: solve a coarse lattice and refine only where neighbouring placements disagree",
    )
    p.add_argument(
        "--adaptive-polish",
        type=int,
        default=0,
        metavar="N",
        help="with --adaptive: N rounds that also solve filled placements next to the boundary (exact boundary, "
        "about 40%% more placements)",
    )
    p.add_argument(
        "--margin",
        action="store_true",
        help='also store the signed margins (as the spec\'s "margin": true) and draw them; about 3x slower',
    )
    p.add_argument(
        "--verdicts-only",
        action="store_true",
        help='no Q (as the spec\'s "verdicts_only": true): q + 1 programs per object instead of 2q, faster',
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p = sub.add_parser("optimise", help="search finger placements that maximise the AFC quality of one kind")
    p.add_argument(
        "scene", metavar="SCENE.json", help="objects with radius and object contacts; its fingers are ignored"
    )
    p.add_argument("--fingers", type=int, required=True, help="number of fingers to place")
    p.add_argument("--kind", choices=("first", "second"), default="second")
    p.add_argument(
        "--loss",
        choices=("quality", "margin"),
        default="quality",
        help="quality: -log smoothed Q; margin: plus the distance to AFC (results/optimise_margin)",
    )
    p.add_argument(
        "--out", required=True, metavar="DIR", help="writes best.json, result.json, convergence.png, grasp.png"
    )
    p.add_argument("--starts", type=int, default=128, help="random starts, optimised together in one batch")
    p.add_argument("--steps", type=int, default=300, help="Adam steps on the smoothed quality")
    p.add_argument("--lr", type=float, default=0.05)
    p.add_argument(
        "--mu", type=float, default=None, help="fingers' mu (default: the scene's fingers' or contacts' mean)"
    )
    p.add_argument("--seed", type=int, default=0)
    return parser


def main(argv=None) -> int:
    """Run the command line; returns the exit status (argparse itself exits with 2 on a usage error)."""
    args = _parser().parse_args(argv)
    try:
        _configure_process()
        if args.command == "check":
            rc = cmd_check(args)
        elif args.command == "sweep":
            rc = cmd_sweep(args)
        else:
            rc = cmd_optimise(args)
        sys.stdout.flush()
        return rc
    except KeyboardInterrupt:
        hint = ": rerun the same command to resume" if args.command == "sweep" else ""
        print(f"\nafc-jax: interrupted{hint}", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away (e.g. `| head`): exit quietly, and keep Python from complaining at shutdown
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, as a shell reports a command ended by a closed pipe


def _one_kernel_loops(environ) -> None:
    """Ask XLA's CPU backend, for this process only and before JAX starts, to compile each while loop
    into one kernel (``afc_jax._lp.loops_in_one_kernel``: the LP engine runs up to 2x faster), unless the
    user's ``XLA_FLAGS`` already sets backend options."""
    from ._lp import ONE_KERNEL_FLAG

    flags = environ.get("XLA_FLAGS", "")
    if "--xla_backend_extra_options" not in flags:
        environ["XLA_FLAGS"] = " ".join(filter(None, [flags, ONE_KERNEL_FLAG]))


def _keep_freed_memory() -> None:
    """Let this process's allocator keep the memory XLA frees for the next call's buffers (glibc only):
    by default each buffer above a few MB is a fresh mapping, returned to the system when freed, so
    every call of a compiled program faults its pages in and the kernel zeroes them again. Measured on
    the 3D mixed file's ``check``: minor page faults 143,000-167,000 against 98,000-107,000 and system
    time 0.75-0.85 s against 0.45-0.59 s (five alternated runs each)."""
    import ctypes
    import platform

    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return
    M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_THRESHOLD = -1, -2, -3  # glibc's malloc.h
    libc.mallopt(M_MMAP_THRESHOLD, 32 << 20)  # buffers up to 32 MB from the heap (glibc's largest value)
    libc.mallopt(M_TRIM_THRESHOLD, 256 << 20)  # freed memory kept up to 256 MB
    libc.mallopt(M_TOP_PAD, 64 << 20)  # and the heap grown 64 MB at a time


def _quick_thread_switches() -> None:
    """Hand the GIL between this process's threads every 0.5 ms rather than Python's 5 ms: a thread that
    leaves the interpreter (an executable's load, a compiled call) waits up to the switch interval to get
    it back while the reading or the rows' conversion runs Python in the main thread. Measured on the
    3D mixed file's ``check`` (2,555 scenes, 2-core machine, six alternated runs each): the first
    executable's load beside the reading 0.23-0.24 s against 0.31-0.36 s (alone: 0.23 s), the whole
    run 1.72 s against 1.78 s (median); the mixed file 2.30 s against 2.35 s. Process-wide, so only
    for the console script (``run``), not for ``main`` called from a program."""
    sys.setswitchinterval(5e-4)


def run() -> None:
    """The ``afc-jax`` console script: :func:`main`, then a quick exit. Once every output is written and
    flushed (files are closed by the commands, worker threads joined, Dask clients closed) and the exit
    handlers have run, the process ends without tearing the interpreter down: freeing XLA's compiled
    programs and a last garbage collection took 0.50-0.57 s after a 4.5 s ``check`` of 2,555 3D scenes
    on a 2-core machine (0.05-0.06 s now), with nothing left to do. ``main`` itself (for callers in
    Python) returns normally."""
    import atexit
    import logging
    import os

    _one_kernel_loops(os.environ)
    _keep_freed_memory()
    _quick_thread_switches()
    rc = main()
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except (BrokenPipeError, ValueError):  # the reader went away, or a stream was closed: nothing to flush
        rc = rc or 141
    logging.shutdown()
    atexit._run_exitfuncs()  # what a normal exit would run (JAX's and Dask's handlers), then no teardown
    os._exit(rc)


if __name__ == "__main__":  # pragma: no cover
    run()
