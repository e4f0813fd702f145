"""One sweep worker per GPU (warp_impact/sweep.py: worker_gpus, pinned_gpu, the PinGPU worker plugin): a local
cluster's workers are pinned to the host's GPUs in turn (CUDA_VISIBLE_DEVICES, so each worker's cuda:0 is its
own GPU), every case runs once, and the rows equal the in-process sweep's. On this CPU the GPU list is faked
(WARP_IMPACT_GPUS) and the cases run on the CPU: what is tested is the pinning and the distribution of cases."""

import csv

import pytest

from test_batched import SWEEP6
from test_sweep import physics_rows, write
from warp_impact.sweep import GPUS_ENV, load_sweep, pinned_gpu, run_sweep, worker_gpus


def test_workers_are_pinned_to_the_gpus_in_turn():
    gpus = ["3", "5"]
    assert [pinned_gpu(k, gpus) for k in range(5)] == ["3", "5", "3", "5", "3"]
    assert pinned_gpu("1", gpus) == "5"  # worker names may come as text


def test_the_gpu_list(tmp_path, monkeypatch):
    sw = load_sweep(write(tmp_path, SWEEP6), device="cpu")
    monkeypatch.delenv(GPUS_ENV, raising=False)
    assert worker_gpus(sw) == []  # CPU cases: no pinning
    monkeypatch.setenv(GPUS_ENV, "0, 1,2")
    assert worker_gpus(sw) == ["0", "1", "2"]
    monkeypatch.setenv(GPUS_ENV, "")
    assert worker_gpus(sw) == []


@pytest.mark.cpu_only
def test_a_local_cluster_runs_every_case_once_one_worker_per_gpu(tmp_path, monkeypatch):
    f = write(tmp_path, SWEEP6)
    one = run_sweep(load_sweep(f, out=str(tmp_path / "one"), device="cpu"), progress=False)
    monkeypatch.setenv(GPUS_ENV, "3,5")  # a host with two GPUs, faked
    two = run_sweep(load_sweep(f, out=str(tmp_path / "two"), device="cpu"), workers=2, progress=False)
    assert one.ran == two.ran == 6
    assert physics_rows(tmp_path / "one") == physics_rows(tmp_path / "two")  # every case once, the same rows
    workers = [r["worker"] for r in csv.DictReader(open(tmp_path / "two" / "results.csv"))]
    pins = {w.rsplit(":", 1)[1] for w in workers}
    assert pins == {"gpu3", "gpu5"}  # both workers took cases, each pinned to its own GPU
    assert len({w.rsplit(":", 1)[0] for w in workers}) == 2  # two worker processes
