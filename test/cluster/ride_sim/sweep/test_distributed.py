"""ride-sim sweep on a real Dask cluster: ``dask scheduler`` and two ``dask worker`` processes.

Everything listens on 127.0.0.1 only, on free ports picked by the operating system.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from ride_sim.cli import main
from ride_sim.sweep import load_sweep
from ride_sim.sweep.results import TIMING_COLUMNS
from ride_sim.sweep.runner import run_sweep

DASK = Path(sys.executable).parent / "dask"

SWEEP = """
name: distributed
base: {model: quarter_car_2dof, road: iso8608_C, controller: skyhook, duration_s: 2.0, rate_hz: 500, settle_s: 0.5}
realisations: 3
axes:
  controller.damping_n_s_m: [800, 3200]
  speed_m_s: [10, 20]
"""
N_CASES = 12


class Cluster:
    """A scheduler and ``n`` workers (no nanny: a worker is one process that can be killed)."""

    def __init__(self, tmp: Path, n_workers: int = 2):
        self.tmp = tmp
        self.procs: list[subprocess.Popen] = []
        env = dict(os.environ, DASK_DISTRIBUTED__WORKER__DAEMON="False")
        info = tmp / "scheduler.json"
        self.logs = []
        self.scheduler = self._start([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", "0",
                                      "--dashboard-address", "127.0.0.1:0", "--scheduler-file", str(info)],
                                     env, "scheduler")
        deadline = time.monotonic() + 60
        while True:  # until the scheduler file is written whole
            try:
                self.address = json.loads(info.read_text())["address"]
                break
            except (OSError, ValueError, KeyError):
                if time.monotonic() > deadline or self.scheduler.poll() is not None:
                    raise RuntimeError(f"dask scheduler did not start: {self.log_text()}") from None
                time.sleep(0.1)
        assert self.address.startswith("tcp://127.0.0.1:"), self.address
        self.workers = [self._start([str(DASK), "worker", self.address, "--host", "127.0.0.1", "--nthreads", "1",
                                     "--no-nanny", "--no-dashboard", "--name", f"w{i}"], env, f"worker{i}")
                        for i in range(n_workers)]
        from distributed import Client

        if n_workers:
            with Client(self.address, timeout="30s") as client:
                client.wait_for_workers(n_workers, timeout=90)

    def _start(self, cmd: list[str], env: dict, name: str) -> subprocess.Popen:
        log = (self.tmp / f"{name}.log").open("w")
        self.logs.append(log)
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=self.tmp)
        self.procs.append(proc)
        return proc

    def log_text(self) -> str:
        return "\n".join(p.read_text()[-2000:] for p in sorted(self.tmp.glob("*.log")))

    def close(self) -> None:
        """Workers killed (they hold nothing), then the scheduler stopped."""
        for p in self.workers:
            if p.poll() is None:
                p.kill()
            p.wait()
        self.scheduler.terminate()
        try:
            self.scheduler.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.scheduler.kill()
            self.scheduler.wait()
        for log in self.logs:
            log.close()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """One cluster for the module; the worker-kill test, last, takes one of its workers."""
    c = Cluster(tmp_path_factory.mktemp("cluster"))
    yield c
    c.close()


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("sweep") / "s.yaml"
    path.write_text(textwrap.dedent(SWEEP))
    return path


@pytest.fixture(scope="module")
def serial_rows(sweep) -> list[dict]:
    """The reference: the same sweep run serially in this process, without Dask."""
    out = sweep.parent / "serial.parquet"
    run_sweep(load_sweep(sweep), out, serial=True, stream=None)
    return rows(out)


def rows(path: Path) -> list[dict]:
    return pq.read_table(path).drop_columns(list(TIMING_COLUMNS)).to_pylist()


def test_sweep_through_the_scheduler_equals_the_serial_run(cluster, sweep, serial_rows, tmp_path, capsys):
    dist = tmp_path / "dist.parquet"
    assert main(["sweep", "run", str(sweep), "--out", str(dist), "--scheduler", cluster.address,
                 "--chunk-size", "2"]) == 0
    captured = capsys.readouterr()
    assert "Dask dashboard: http://127.0.0.1:" in captured.err and "ETA" in captured.err
    assert f"scheduler {cluster.address}" in captured.out
    got = rows(dist)
    assert len(serial_rows) == N_CASES and [r["case_id"] for r in got] == list(range(N_CASES))
    assert got == serial_rows  # bit for bit: the same arithmetic, wherever it ran
    assert all(r["status"] == "ok" for r in got)
    assert '"threads": 2' in pq.read_schema(dist).metadata[b"ride_sim.run"].decode()  # both workers



def test_optimise_and_sobol_through_the_scheduler_equal_their_serial_runs(cluster, tmp_path):
    """sweep optimise and sweep sobol on the user's cluster: the same trials and designs."""
    spec = tmp_path / "o.yaml"
    spec.write_text("name: o\nbase: {model: quarter_car_2dof, road: iso8608_C, "
                    "controller: skyhook, duration_s: 1.0, rate_hz: 500, settle_s: 0.2}\n"
                    "conditions: {road: [C, D], realisations: 2}\naxes:\n"
                    "  controller.damping_n_s_m: {min: 500, max: 4000, count: 2}\n"
                    "optimise: {trials: 4, batch: 2}\n")
    # 4 trials, and 2 x (1 axis + 2) Saltelli designs, each of 2 conditions x 2 realisations
    for cmd, name, extra, n in (("optimise", "o.parquet", [], 16),
                                ("sobol", "s", ["--samples", "2"], 24)):
        serial, dist = tmp_path / f"serial-{name}", tmp_path / f"dist-{name}"
        assert main(["sweep", cmd, str(spec), "--out", str(serial), "--serial", "-q", *extra]) == 0
        assert main(["sweep", cmd, str(spec), "--out", str(dist), "--scheduler", cluster.address,
                     "-q", *extra]) == 0
        if cmd == "sobol":
            serial, dist = serial / "cases.parquet", dist / "cases.parquet"
        assert rows(dist) == rows(serial) and len(rows(serial)) == n

def test_a_worker_killed_mid_sweep_every_case_exactly_once(cluster, sweep, serial_rows, tmp_path):
    spec = load_sweep(sweep)
    victim = cluster.workers[0]
    parts_seen: list[int] = []

    def kill_after_first_part(n: int) -> None:
        parts_seen.append(n)
        if len(parts_seen) == 1:
            victim.send_signal(signal.SIGKILL)
            victim.wait(timeout=10)

    out = tmp_path / "dist.parquet"
    # one case per task, at most 6 tasks in flight: 6 of the 12 are submitted after the kill
    summary = run_sweep(spec, out, scheduler=cluster.address, chunk_size=1, stream=None,
                        on_part=kill_after_first_part)
    assert victim.returncode == -signal.SIGKILL
    assert len(parts_seen) == N_CASES and summary.computed == N_CASES and summary.lost == 0, summary.lost_reasons
    got = rows(out)
    assert [r["case_id"] for r in got] == list(range(N_CASES))  # every case exactly once
    assert got == serial_rows


def test_a_scheduler_killed_mid_sweep_is_one_line_exit_1_and_resume_completes(sweep, serial_rows, tmp_path, capsys,
                                                                               monkeypatch):
    from ride_sim.sweep import cluster as sweep_cluster
    from ride_sim.sweep import runner

    # the client gives a lost scheduler its connect timeout (20 s) to come back: 4 s here, the same path
    monkeypatch.setattr(sweep_cluster, "CONNECT_TIMEOUT_S", 4.0)
    monkeypatch.setattr(runner, "SCHEDULER_GONE_S", 8.0)
    (tmp_path / "own").mkdir()
    own = Cluster(tmp_path / "own", n_workers=1)
    out = tmp_path / "dist.parquet"
    seen: list[int] = []

    def kill_scheduler(n: int) -> None:
        seen.append(n)
        if len(seen) == 1:
            own.scheduler.send_signal(signal.SIGKILL)
            own.scheduler.wait(timeout=10)

    real = runner.run_sweep
    monkeypatch.setattr(runner, "run_sweep", lambda *a, **k: real(*a, **{**k, "on_part": kill_scheduler}))
    try:
        t0 = time.monotonic()
        code = main(["sweep", "run", str(sweep), "--out", str(out), "--scheduler", own.address, "--chunk-size", "1",
                     "--quiet"])
        took = time.monotonic() - t0
    finally:
        own.close()
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and took < 120, (code, took)
    assert err and all(line.startswith("ride-sim: ") for line in err) and "Traceback" not in "\n".join(err), err
    assert any("scheduler" in line and "--resume" in line for line in err), err
    done = pq.read_table(out).column("case_id").to_pylist() if out.exists() else []
    assert 1 <= len(seen) and len(done) == len(seen) < N_CASES
    assert main(["sweep", "run", str(sweep), "--out", str(out), "--serial", "--resume", "--quiet"]) == 0
    assert rows(out) == serial_rows


def _refused_quickly(argv: list[str], capsys, words: str, limit_s: float) -> None:
    t0 = time.monotonic()
    assert main(argv) == 2
    took = time.monotonic() - t0
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and words in err, err
    assert took < limit_s, took


def test_the_stated_scheduler_timeouts():
    from ride_sim.sweep import cluster as cl

    assert (cl.CONNECT_TIMEOUT_S, cl.WORKER_WAIT_S) == (20.0, 60.0)


@pytest.mark.parametrize("server", ["silent", "http"])
def test_a_scheduler_address_that_is_no_dask_scheduler_is_refused_within_the_timeout(server, sweep, tmp_path, capsys,
                                                                                       monkeypatch):
    """A TCP listener that never answers and an HTTP server, both on 127.0.0.1: Dask's own connect
    timeout does not cover its handshake, which waited for good."""
    import http.server
    import socket
    import threading

    from ride_sim.sweep import cluster as cl

    monkeypatch.setattr(cl, "CONNECT_TIMEOUT_S", 3.0)
    out = tmp_path / "r.parquet"
    if server == "silent":
        listener = socket.socket()
        listener.bind(("127.0.0.1", 0))
        listener.listen(8)  # the kernel accepts the connection; nobody ever reads or writes
        port, stop = listener.getsockname()[1], listener.close
    else:
        class Quiet(http.server.BaseHTTPRequestHandler):
            def log_message(self, *args) -> None:  # not on the test's stderr
                pass

        httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Quiet)
        thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.1}, daemon=True)
        thread.start()
        port = httpd.server_address[1]

        def stop() -> None:
            httpd.shutdown()
            httpd.server_close()
            thread.join(timeout=10)
    try:
        _refused_quickly(["sweep", "run", str(sweep), "--out", str(out), "--scheduler", f"tcp://127.0.0.1:{port}",
                          "--quiet"], capsys, "--scheduler: cannot reach the Dask scheduler at", 3.0 + 15.0)
    finally:
        stop()
    assert not out.exists() and not (tmp_path / "r.parquet.parts").exists()


def test_a_scheduler_without_workers_is_refused_after_the_wait(sweep, tmp_path, capsys, monkeypatch):
    from ride_sim.sweep import cluster as cl

    monkeypatch.setattr(cl, "WORKER_WAIT_S", 2.0)
    (tmp_path / "own").mkdir()
    own = Cluster(tmp_path / "own", n_workers=0)
    out = tmp_path / "r.parquet"
    try:
        _refused_quickly(["sweep", "run", str(sweep), "--out", str(out), "--scheduler", own.address, "--quiet"],
                         capsys, f"has no worker after 2 s (start one with `dask worker {own.address}`)", 60.0)
    finally:
        own.close()
    assert not out.exists() and not (tmp_path / "r.parquet.parts").exists()


@pytest.mark.parametrize("address, words", [
    ("tls://127.0.0.1:8786", "only tcp://"),
    ("ucx://127.0.0.1:8786", "only tcp://"),
    ("tcp://127.0.0.1:99999", "port"),
    ("tcp://127.0.0.1:http", "port"),
    ("tcp://", "expected a scheduler address"),
])
def test_a_scheduler_address_of_another_form_is_refused_before_any_connection(address, words, sweep, tmp_path, capsys):
    out = tmp_path / "r.parquet"
    _refused_quickly(["sweep", "run", str(sweep), "--out", str(out), "--scheduler", address], capsys, words, 10.0)
    assert not out.exists()
