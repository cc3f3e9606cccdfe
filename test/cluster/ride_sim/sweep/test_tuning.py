"""Tuning candidates on a Dask cluster (127.0.0.1 only) give the serial optimisers' result."""

from __future__ import annotations

import pickle
import socket

import numpy as np
import pytest
import yaml

from ride_controller.optimise import Limits, make_scenario, optimise_passive, optimise_pid, passive_problem
from ride_controller.pid import PIDGains
from ride_sim.core import config as cfg
from ride_sim.cli import main
from ride_sim.core.model import load_model
from ride_sim.sweep.cluster import dask_client
from ride_sim.sweep.tuning import ClusterEvaluator, TuningJob

MODEL = "quarter_car"
KEYWORDS = dict(road="iso8608_C", rate_hz=500.0, duration_s=1.0, n_realisations=2, seed=3, target="head",
                limits=Limits(), actuator_delay_steps=1, fade_in_m=20.0, speed_m_s=None)


@pytest.fixture(scope="module")
def client():
    with dask_client(None, 2) as connection:
        connection.client.wait_for_workers(2, timeout=120)
        assert connection.client.scheduler.address.startswith("tcp://127.0.0.1:")
        yield connection.client


@pytest.fixture(scope="module")
def model():
    return load_model(MODEL, None)


def _base(model):
    from ride_controller.loader import build_controller

    data, path = cfg.load("controllers", "pid_seed")
    return build_controller(data, model, KEYWORDS["rate_hz"], source=str(path), check_stability=False)


def _same_figures(a, b):
    for key in ("target_aw", "target_peak", "travel_peak_m", "travel_rms_m", "tyre_load_rms", "force_peak_n",
                "force_rate_n_s", "spectral_radius"):
        assert getattr(a, key) == pytest.approx(getattr(b, key), rel=1e-12, abs=1e-15), key
    np.testing.assert_allclose(a.per_realisation_aw, b.per_realisation_aw, rtol=1e-12)


def test_the_job_carries_no_road(model):
    """What a worker receives does not grow with the roads (it samples them itself)."""
    longer = dict(KEYWORDS, duration_s=20.0, n_realisations=8)
    short_job, long_job = (TuningJob("pid", model, kw, base=_base(model), token="t") for kw in (KEYWORDS, longer))
    assert make_scenario(model, **longer).road.nbytes > 100 * len(pickle.dumps(short_job))
    assert abs(len(pickle.dumps(long_job)) - len(pickle.dumps(short_job))) < 16


def test_pid_tuning_through_the_cluster_equals_the_serial_run(client, model):
    base = _base(model)
    scenario = make_scenario(model, **KEYWORDS)
    starts = [[lp.gains for lp in base.loops], [PIDGains(1000.0, 10.0, 10.0)] * len(base.loops)]
    serial = optimise_pid(scenario, base, starts=starts, max_evaluations=100, verify=False)
    evaluator = ClusterEvaluator(client, TuningJob("pid", model, KEYWORDS, base=base, name="pid_tuned"))
    remote = optimise_pid(scenario, base, starts=starts, max_evaluations=100, verify=False,
                          evaluate_candidates=evaluator, parallel_starts=True)
    assert evaluator.submitted == remote.evaluations == serial.evaluations
    assert remote.parameters.keys() == serial.parameters.keys()
    for key, value in serial.parameters.items():
        assert remote.parameters[key] == pytest.approx(value, rel=1e-12, abs=1e-12), key
    assert list(remote.start_cost.values()) == pytest.approx(list(serial.start_cost.values()), rel=1e-12)
    _same_figures(remote.best, serial.best)
    # the tuned gains moved off the starts: the comparison is of an optimisation, not of a start point
    assert serial.best.target_aw < serial.reference.target_aw


def test_passive_tuning_through_the_cluster_equals_the_serial_run(client, model):
    scenario = make_scenario(model, **KEYWORDS)
    ranges = {"links.seat.damping_n_s_m": (200.0, 4000.0), "links.seat.stiffness_n_m": (10000.0, 100000.0)}
    serial = optimise_passive(scenario, MODEL, parameters=ranges, max_evaluations=25, verify=False)
    job = TuningJob("passive", model, KEYWORDS, problem=passive_problem(MODEL, parameters=ranges))
    evaluator = ClusterEvaluator(client, job)
    remote = optimise_passive(scenario, MODEL, parameters=ranges, max_evaluations=25, verify=False,
                              evaluate_candidates=evaluator)
    assert evaluator.submitted == remote.evaluations == serial.evaluations
    for key, value in serial.parameters.items():
        assert remote.parameters[key] == pytest.approx(value, rel=1e-12), key
    _same_figures(remote.best, serial.best)
    assert serial.parameters != serial.nominal  # it did move


CLI = ["tune", "passive", "--model", MODEL, "--realisations", "2", "--duration", "1", "--rate", "500",
       "--max-evaluations", "12", "--held-out", "0", "--no-verify", "--quiet",
       "--param", "links.seat.damping_n_s_m=200:4000"]


def test_cli_passive_on_a_scheduler_writes_the_serial_result(client, tmp_path, capsys):
    assert main(CLI + ["--write", str(tmp_path / "serial.yaml")]) == 0
    assert main(CLI + ["--write", str(tmp_path / "cluster.yaml"), "--scheduler", client.scheduler.address]) == 0
    serial = yaml.safe_load((tmp_path / "serial.yaml").read_text())["overrides"]
    remote = yaml.safe_load((tmp_path / "cluster.yaml").read_text())["overrides"]
    assert serial.keys() == remote.keys()
    for key, value in serial.items():
        assert remote[key] == pytest.approx(value, rel=1e-12), key


@pytest.mark.parametrize("extra, message", [
    (["--scheduler", "nonsense"], "--scheduler: expected a scheduler address"),
    (["--scheduler", "tcp://127.0.0.1:8786", "--workers", "2"], "--workers is for the local cluster"),
    (["--workers", "0"], "--workers: must be >= 1"),
])
@pytest.mark.parametrize("command", ["passive", "optimise"])
def test_cli_bad_cluster_options_are_one_line_and_exit_2(command, extra, message, capsys):
    args = list(CLI)
    args[1] = command
    if command == "optimise":
        args = args[:args.index("--param")]
    assert main(args + extra) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and "Traceback" not in err


def test_cli_unreachable_scheduler_is_one_line_and_exit_2(capsys, monkeypatch):
    from ride_sim.sweep import cluster

    # Dask retries a refused connection until the deadline: a shorter one, the same path
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 3.0)
    with socket.socket() as s:   # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    assert main(CLI + ["--scheduler", f"tcp://127.0.0.1:{port}"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--scheduler: cannot reach the Dask scheduler" in err and "\n" not in err


def test_the_sweeps_local_cluster_polls_less_than_dasks_interactive_defaults(client):
    # the settings reach the worker processes (the nanny hands its configuration over): on two
    # cores Dask's 20 ms / 100 ms / 10 ms polling is CPU taken from the cases
    # (bench/DESIGN_NOTES.md, "The sweep's driver shares its core with the workers")
    import dask

    from ride_sim.sweep.cluster import LOCAL_CLUSTER_CONFIG

    def settings():
        return {key: dask.config.get(key) for key in LOCAL_CLUSTER_CONFIG}

    for seen in client.run(settings).values():
        assert seen == LOCAL_CLUSTER_CONFIG
