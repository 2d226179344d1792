"""Scale-out: a sweep sharded over two host CPU devices, and on a local Dask cluster with a worker killed
midway, gives exactly the one-machine result."""

import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from conftest import ROOT
from afc_jax.sweep import run_sweep

SPEC = json.loads((ROOT / "sweeps" / "specs" / "line3_three_fingers.json").read_text())
for _a in SPEC["axes"]:
    _a["values"]["num"] = 30  # 27,000 placements


def same(a_dir, b_dir):
    a, b = np.load(a_dir / "sweep.npz"), np.load(b_dir / "sweep.npz")
    assert sorted(a.files) == sorted(b.files)
    for k in a.files:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref")
    run_sweep(SPEC, out, memory_mb=120, samples_out=0)
    return out


def test_two_host_cpu_devices_shard_the_sweep_and_are_identical(reference, tmp_path):
    """Two forced host CPU devices: every chunk is sharded over both (jax.sharding, in pieces of 999
    placements per device here, so the last piece of each chunk is padded) and the result equals the
    one-device run bit for bit."""
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(SPEC))
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2", "AFC_JAX_DEVICE_BATCH": "999"}
    env.pop("AFC_JAX_MULTI_DEVICE", None)
    code = (
        "import sys, jax, afc_jax, json; from afc_jax.sweep import run_sweep; import afc_jax.distributed as d; "
        "assert len(jax.local_devices()) == 2 and d.use_multi_device(); calls = []; orig = d.solve_sharded; "
        "d.solve_sharded = lambda *a, **k: (calls.append(a[2].shape[0]), orig(*a, **k))[1]; "
        f"run_sweep(json.load(open({str(path)!r})), {str(tmp_path / 'out')!r}, memory_mb=120, samples_out=0); "
        "assert len(calls) >= 2, calls; print('sharded chunks', calls)"
    )
    r = subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=600, capture_output=True, text=True)
    assert "sharded chunks" in r.stdout
    same(reference, tmp_path / "out")


def test_device_batch_must_be_a_positive_integer(monkeypatch):
    from afc_jax.distributed import device_batch

    monkeypatch.setenv("AFC_JAX_DEVICE_BATCH", "999")
    assert device_batch() == 999
    for bad in ("0", "-5", "lots", "2.5"):
        monkeypatch.setenv("AFC_JAX_DEVICE_BATCH", bad)
        with pytest.raises(ValueError, match=r"AFC_JAX_DEVICE_BATCH: must be a positive integer.*" + bad):
            device_batch()


def test_dask_cluster_with_a_worker_killed(reference, tmp_path):
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
        distributed.Client(cluster) as client,
    ):
        out = tmp_path / "cluster"
        result = {}

        def run():
            result["summary"] = run_sweep(SPEC, out, memory_mb=120, samples_out=0, scheduler=client)

        th = threading.Thread(target=run)
        th.start()
        deadline = time.time() + 300
        while len(list((out / "chunks").glob("chunk_??????.npz"))) < 3 and time.time() < deadline:
            time.sleep(0.05)
        at_kill = len(list((out / "chunks").glob("chunk_??????.npz")))
        pids = client.run(os.getpid)
        victim = sorted(pids.values())[0]
        os.kill(victim, signal.SIGKILL)  # the nanny restarts it; its task runs again elsewhere
        th.join(timeout=600)
        assert not th.is_alive()
    s = result["summary"]
    assert s["computed_now"] == s["placements"] == 27000 and s["resumed_from_disk"] == 0
    assert 3 <= at_kill < -(-27000 // s["chunk"])  # the worker died in the middle of the sweep
    assert not list((out / "chunks").glob("*.tmp.npz"))
    same(reference, out)
    # run again on the finished folder: nothing is computed twice
    again = run_sweep(SPEC, out, memory_mb=120, samples_out=0)
    assert again["computed_now"] == 0


def test_unreachable_scheduler_is_a_clear_error(tmp_path, capsys):
    dask = pytest.importorskip("dask")
    pytest.importorskip("distributed")
    from afc_jax.cli import main

    path = tmp_path / "spec.json"
    path.write_text(json.dumps(SPEC))
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        assert (
            main(["sweep", str(path), "--out", str(tmp_path / "o"), "--quiet", "--scheduler", "tcp://127.0.0.1:1"]) == 2
        )
    err = capsys.readouterr().err
    assert "scheduler 'tcp://127.0.0.1:1': cannot connect" in err


def test_adaptive_sweep_on_a_dask_cluster_equals_the_local_one(tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = json.loads((ROOT / "sweeps" / "specs" / "case2_end_fingers.json").read_text())
    for a in spec["axes"]:
        a["values"]["num"] = 128
    local = run_sweep(spec, tmp_path / "local", samples_out=0, adaptive=True, memory_mb=4)
    with (
        distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
        distributed.Client(cluster) as client,
    ):
        remote = run_sweep(spec, tmp_path / "dask", samples_out=0, adaptive=True, memory_mb=4, scheduler=client)
    assert remote["evaluated"] == local["evaluated"] and remote["adaptive"]["levels"] == local["adaptive"]["levels"]
    assert len(list((tmp_path / "dask" / "chunks").rglob("chunk_*.npz"))) > 2
    same(tmp_path / "local", tmp_path / "dask")


def test_a_task_run_again_after_its_worker_died_still_counts_its_chunk(reference, tmp_path):
    """A worker can die after writing its chunk's file and before its result reaches the driver; Dask then
    runs the task again. The second attempt finds the file, does not compute it again, and still reports
    the chunk's placements (they were computed by this run), so ``computed_now`` stays exact."""
    from afc_jax._dask import _dask_task

    size = json.loads((reference / "sweep.json").read_text())["chunk"]
    (tmp_path / "chunks").mkdir()  # the driver makes the folder before it submits tasks
    first = _dask_task(SPEC, str(tmp_path), 1, size)
    path = next((tmp_path / "chunks").glob("chunk_000001.npz"))
    stamp = path.stat().st_mtime_ns
    again = _dask_task(SPEC, str(tmp_path), 1, size)
    assert first == again == min(size, 27000 - size) and path.stat().st_mtime_ns == stamp
