"""lp.jobs: many independent jobs in-process and on Dask, with the same results whatever the number
of workers; failures, time-outs and a killed worker recorded without losing or duplicating a job;
an existing cluster by its scheduler address."""
from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from lp.errors import InputError
from lp.jobs import job_rng, job_seed, run_jobs, scheduler_address, summary_counts

sys.path.insert(0, str(Path(__file__).parent))
import jobs_helpers as h  # noqa: E402

pytest.importorskip("distributed")


def test_job_seed_is_the_spawned_child():
    ss = np.random.SeedSequence(42)
    children = ss.spawn(5)
    for i, child in enumerate(children):
        assert job_seed(42, i).generate_state(4).tolist() == child.generate_state(4).tolist()
    assert job_rng(42, 3).random() == np.random.default_rng(children[3]).random()


def test_bit_identical_for_1_2_4_workers():
    jobs = list(range(12))
    out = {}
    for w in (1, 2, 4):
        res = run_jobs(h.noisy_solve, [2024] * 12, workers=w, progress=False)
        assert [r.index for r in res] == jobs
        assert all(r.ok for r in res), [r.error for r in res]
        out[w] = [r.value for r in res]
    assert out[1] == out[2] == out[4]
    # and a job's value depends on its index: not one value repeated
    assert len(set(out[1])) == 12


def test_failures_are_recorded_and_the_run_goes_on():
    for w in (1, 2):
        res = run_jobs(h.fail_some, [{2, 5}] * 8, workers=w, progress=False)
        assert [r.status for r in res] == ["ok", "ok", "error", "ok", "ok", "error", "ok", "ok"]
        assert res[2].error == "ValueError: job 2 is bad on purpose"
        assert [r.value for r in res if r.ok] == [0, 10, 30, 40, 60, 70]
        assert summary_counts(res) == {"jobs": 8, "ok": 6, "error": 2, "timeout": 0}


@pytest.mark.parametrize("workers", [1, 2])
def test_timeout(workers):
    seconds = [0.05, 60.0, 0.05, 0.05]
    t0 = time.monotonic()
    res = run_jobs(h.sleep_for, [seconds] * 4, workers=workers, job_timeout=1.5, progress=False)
    assert time.monotonic() - t0 < 40
    assert [r.status for r in res] == ["ok", "timeout", "ok", "ok"]
    assert res[1].error == "longer than 1.5 s"


def test_killed_worker_jobs_rerun_elsewhere(tmp_path):
    res = run_jobs(h.die_once, [str(tmp_path)] * 10, workers=2, progress=False)
    assert (tmp_path / "died").exists()  # job 3 did kill its worker once
    assert [r.status for r in res] == ["ok"] * 10, [r.error for r in res]
    assert [r.value[0] for r in res] == list(range(10))  # none lost, none duplicated
    assert res[3].value[1] != int((tmp_path / "died").read_text())  # re-run by another process


def test_set_up_once_per_worker(tmp_path):
    res = run_jobs(h.count_setups, [str(tmp_path)] * 12, workers=2, progress=False)
    assert [r.value for r in res] == [7 + i for i in range(12)]
    files = list(tmp_path.glob("setup-*"))
    assert 1 <= len(files) <= 2
    assert all(f.read_text() == "x\n" for f in files)


def test_bad_options():
    with pytest.raises(InputError, match="--workers"):
        run_jobs(h.fail_some, [set()], workers=0)
    with pytest.raises(InputError, match="--job-timeout"):
        run_jobs(h.fail_some, [set()], workers=1, job_timeout=-1)
    with pytest.raises(InputError, match="not a scheduler address"):
        scheduler_address("localhost:8786")
    with pytest.raises(InputError, match="no valid port"):
        scheduler_address("tcp://localhost:99999")


def test_environment_variable(monkeypatch):
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", "tcp://127.0.0.1:8786")
    assert scheduler_address(None) == "tcp://127.0.0.1:8786"
    assert scheduler_address("tcp://10.0.0.1:1") == "tcp://10.0.0.1:1"
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", "")
    assert scheduler_address(None) is None


def test_unreachable_scheduler():
    port = _free_port()
    with pytest.raises(InputError, match="cannot reach"):
        run_jobs(h.fail_some, [set()], scheduler=f"tcp://127.0.0.1:{port}", progress=False)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_existing_cluster_by_address():
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")]))
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    procs = [subprocess.Popen(dask + ["--host", "127.0.0.1", "--port", str(port), "--no-dashboard"], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
                                       "--nworkers", "2", "--no-dashboard"], env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from distributed import Client

        deadline = time.monotonic() + 60
        while True:
            try:
                with Client(address, timeout=5) as c:
                    if len(c.scheduler_info()["workers"]) == 2:
                        break
            except OSError:
                pass
            assert time.monotonic() < deadline, "the cluster did not come up"
            time.sleep(0.5)
        res = run_jobs(h.noisy_solve, [7] * 6, scheduler=address, progress=False)
        here = run_jobs(h.noisy_solve, [7] * 6, workers=1, progress=False)
        assert [r.value for r in res] == [r.value for r in here]
        assert len({r.worker for r in res}) >= 1 and all(r.worker.startswith("tcp://") for r in res)
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def test_batches_give_the_same_results():
    one = run_jobs(h.noisy_solve, [11] * 9, workers=1, progress=False)
    batched = run_jobs(h.noisy_solve, [11] * 9, workers=2, batch_size=4, progress=False)
    assert [r.value for r in one] == [r.value for r in batched] and [r.index for r in batched] == list(range(9))
    failing = run_jobs(h.fail_some, [{4}] * 6, workers=2, batch_size=3, progress=False)
    assert [r.status for r in failing] == ["ok", "ok", "ok", "ok", "error", "ok"]


def test_the_callers_environment_is_left_as_it_was():
    import os

    before = dict(os.environ)
    run_jobs(h.noisy_solve, [1] * 2, workers=2, progress=False)
    assert dict(os.environ) == before
