"""Tuning candidates evaluated on the sweep's Dask cluster (``tune optimise | passive --scheduler / --workers``).

The optimisers of :mod:`ride_controller.optimise` ask for a list of candidates at a time; a
:class:`ClusterEvaluator` submits one Dask future per candidate and returns the figures in the
order of the candidates. A worker receives the :class:`TuningJob` once (scattered to every
worker) and samples the road realisations itself from the scenario's description (road name,
seeds, rate, ...): no road array crosses the network, only gains or parameter values in and
figures out. A worker runs exactly the function the serial optimiser runs
(:func:`~ride_controller.optimise.pid_candidate_figures`,
:func:`~ride_controller.optimise.passive_candidate_figures`) on the same roads, so a tuning run
gives the same result on the cluster as in process.
"""

from __future__ import annotations

import contextlib
import uuid
from dataclasses import dataclass, field
from typing import Any, Iterator, Mapping, Sequence

from ride_controller.closed_loop import DiscretePlant, discrete_plant
from ride_controller.optimise import (Figures, PassiveProblem, Scenario, make_scenario, passive_candidate_figures,
                                      pid_candidate_figures)
from ride_controller.pid import PIDController

from ride_sim.core.model import Model
from ride_sim.sweep.cluster import dask_client, wait_for_workers


@dataclass
class TuningJob:
    """What every candidate of one tuning run shares: the model, the scenario's description
    (:func:`~ride_controller.optimise.make_scenario` keywords, the road by name) and, for PID
    gains, the base controller; for passive parameters, the :class:`PassiveProblem`."""

    kind: str                                   # "pid" or "passive"
    model: Model
    scenario_keywords: Mapping[str, Any]
    base: PIDController | None = None
    name: str = "pid_tuned"
    problem: PassiveProblem | None = None
    token: str = field(default_factory=lambda: uuid.uuid4().hex)

    def __post_init__(self) -> None:
        if self.kind not in ("pid", "passive"):
            raise ValueError(f"kind must be 'pid' or 'passive', got {self.kind!r}")
        if (self.kind == "pid") != (self.base is not None) or (self.kind == "passive") != (self.problem is not None):
            raise ValueError("a 'pid' job needs base (and no problem), a 'passive' job a problem (and no base)")


#: In a worker process: the scenario (and discrete plant) of the job it evaluates, by token.
_WORKER_SCENARIO: dict[str, tuple[Scenario, DiscretePlant | None]] = {}


def _scenario_of(job: TuningJob) -> tuple[Scenario, DiscretePlant | None]:
    hit = _WORKER_SCENARIO.get(job.token)
    if hit is None:
        from ride_sim.core.blas import limit_threads

        limit_threads(1)  # one BLAS thread per worker thread, also on workers started by hand
        scenario = make_scenario(job.model, **job.scenario_keywords)
        plant = discrete_plant(scenario.model, scenario.rate_hz) if job.kind == "pid" else None
        _WORKER_SCENARIO.clear()  # one tuning run's roads held at a time
        _WORKER_SCENARIO[job.token] = hit = (scenario, plant)
    return hit


def evaluate_candidate(job: TuningJob, candidate: Any) -> Figures | None:
    """One candidate's figures, in a worker (its roads sampled there on the first call of a job)."""
    scenario, plant = _scenario_of(job)
    if job.kind == "pid":
        return pid_candidate_figures(scenario, job.base, candidate, name=job.name, plant=plant)
    return passive_candidate_figures(scenario, job.problem, candidate)


class ClusterEvaluator:
    """``evaluate_candidates`` for the optimisers: one future per candidate, results in order.

    Callable from several threads at once (the parallel starts of ``optimise_pid``).
    """

    def __init__(self, client: Any, job: TuningJob):
        self.client = client
        self.job = job
        self._job = client.scatter(job, broadcast=True, hash=False)
        self.submitted = 0

    def __call__(self, candidates: Sequence[Any]) -> list[Figures | None]:
        futures = [self.client.submit(evaluate_candidate, self._job, c, pure=False) for c in candidates]
        self.submitted += len(futures)
        return list(self.client.gather(futures))


@contextlib.contextmanager
def cluster_evaluator(job: TuningJob, *, scheduler: str | None = None,
                      n_workers: int | None = None) -> Iterator[tuple[ClusterEvaluator, str]]:
    """A :class:`ClusterEvaluator` on ``scheduler`` or a new LocalCluster (see
    :func:`ride_sim.sweep.cluster.dask_client`), and where it computes; closed on exit."""
    with dask_client(scheduler, n_workers) as connection:
        wait_for_workers(connection.client, scheduler or "the local cluster")
        yield ClusterEvaluator(connection.client, job), f"{connection.where}; Dask dashboard: " \
                                                        f"{connection.client.dashboard_link}"
