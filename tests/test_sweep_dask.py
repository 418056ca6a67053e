"""A sweep on an existing Dask cluster gives the same table as the local run.

The test starts a real ``dask scheduler`` and two ``dask worker`` processes on
127.0.0.1 (nothing leaves the loopback interface), runs the toy sweep through
``musv sweep --scheduler tcp://127.0.0.1:PORT`` and compares its ``runs.csv``
with the one of a run on the default ``LocalCluster``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from test_sweep_run import read_table
from test_sweep_spec import write_toy

from musv.cli import main

SRC = Path(__file__).resolve().parents[1] / "src"
#: Bounded waits [s]: a cluster that does not come up fails the test instead of hanging it.
START_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 10.0


def _wait_for(predicate, what: str, procs: list[subprocess.Popen], logs: Path) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    while not predicate():
        dead = [p for p in procs if p.poll() is not None]
        if dead or time.monotonic() > deadline:
            tails = "\n".join(f"--- {f.name}\n{f.read_text()[-2000:]}" for f in sorted(logs.glob("*.log")))
            pytest.fail(f"{what}: {'a process exited' if dead else 'timed out'}\n{tails}")
        time.sleep(0.1)


@pytest.fixture
def loopback_cluster(tmp_path: Path) -> Iterator[str]:
    """``tcp://127.0.0.1:PORT`` of a scheduler with two single-thread workers; shut down after."""
    from distributed import Client

    env = dict(os.environ)
    # The workers unpickle musv's task function, so they must import this checkout's musv.
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(SRC), env.get("PYTHONPATH")) if p)
    logs = tmp_path / "cluster-logs"
    logs.mkdir()
    procs: list[subprocess.Popen] = []

    def start(name: str, *args: str) -> None:
        log = open(logs / f"{name}.log", "w")  # noqa: SIM115 - closed with the process below
        procs.append(subprocess.Popen([sys.executable, "-m", *args], env=env, cwd=tmp_path,
                                      stdout=log, stderr=subprocess.STDOUT))
        log.close()  # the child holds its own descriptor

    scheduler_file = tmp_path / "scheduler.json"
    try:
        start("scheduler", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
              "--no-dashboard", "--scheduler-file", str(scheduler_file),
              "--idle-timeout", "300")  # a leaked scheduler still exits on its own
        _wait_for(scheduler_file.exists, "dask scheduler", procs, logs)
        time.sleep(0.2)  # the file is written in one go, but let it land
        address = json.loads(scheduler_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for i in (1, 2):
            start(f"worker{i}", "distributed.cli.dask_worker", address, "--host", "127.0.0.1",
                  "--nthreads", "1", "--no-nanny", "--no-dashboard", "--name", f"worker{i}",
                  "--local-directory", str(tmp_path / f"worker{i}"),
                  "--death-timeout", "30")  # a leaked worker exits once the scheduler is gone
        with Client(address, timeout=START_TIMEOUT_S) as client:
            client.wait_for_workers(2, timeout=START_TIMEOUT_S)
            assert len(client.scheduler_info()["workers"]) == 2
        yield address
    finally:
        # Workers first, each to its end, then the scheduler: a worker whose
        # scheduler is already gone waits for it to come back before exiting.
        for p in reversed(procs):
            p.terminate()
            try:
                p.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=STOP_TIMEOUT_S)


def test_sweep_through_scheduler_matches_the_local_run(loopback_cluster, tmp_path, capsys):
    sweep = write_toy(tmp_path)
    local, remote = tmp_path / "local", tmp_path / "remote"
    assert main(["sweep", str(sweep), "--out", str(local), "--no-plots"]) == 0
    capsys.readouterr()
    # batch 3: several runs per task, and a last task of two
    assert main(["sweep", str(sweep), "--out", str(remote), "--scheduler", loopback_cluster,
                 "--batch", "3", "--no-plots"]) == 0
    out = capsys.readouterr().out
    assert f"connected to {loopback_cluster}: 2 worker(s), 2 thread(s)" in out
    assert "[8/8] runs done" in out
    rows = read_table(remote)
    assert len(rows) == 8
    assert rows == read_table(local)


def test_unreachable_scheduler_is_a_one_line_error(tmp_path, capsys, monkeypatch):
    import socket

    from musv.studies.sweep import run as sweep_run

    with socket.socket() as s:  # a loopback port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setattr(sweep_run, "CONNECT_TIMEOUT_S", 2.0)
    code = main(["sweep", str(write_toy(tmp_path)), "--out", str(tmp_path / "out"), "--scheduler",
                 f"tcp://127.0.0.1:{port}"])
    assert code == 2
    assert "cannot reach the Dask scheduler" in capsys.readouterr().err
