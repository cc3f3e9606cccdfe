"""``ride-sim sweep optimise``: Optuna over a sweep file's design axes, on the sweep's Dask cluster.

The search space is the sweep file's design ``axes``: a range axis (``{min:, max:}``, any ``count``
ignored) is a continuous parameter (log-uniform with ``scale: log``), a listed axis a categorical
one. A trial is one design: it runs on every operating condition and road realisation of the file,
exactly as a design of ``sweep run`` (:func:`design_cases`,
:func:`ride_sim.sweep.evaluate.run_chunk`), and its objectives are the file's ``aggregate`` over
the conditions of the metrics named in ``optimise.objectives``, computed by the code ``sweep
report`` and ``sweep best`` rank by (:func:`ride_sim.sweep.report.designs_of`). All objectives
are minimised; more than one makes the study multi-objective (its answer is a Pareto front).
The file's ``limits`` are Optuna constraints (``Trial.set_constraint``, Optuna 5's replacement of
a sampler's ``constraints_func``: aggregate - limit <= 0), so infeasible trials are known to the
sampler and left out of the best trials.

Execution is ask-and-tell: ``batch`` trials are asked, their cases run as Dask tasks (one per
trial and condition), and the trials are told in trial order once the batch is done. The trials
therefore depend on the seed and the batch size only, not on the number of workers, their speed
or the order in which tasks finish (optuna-integration's DaskStorage would share one study between
worker processes, each running its own trials: the trials would depend on timing).

The result is a sweep result (:mod:`ride_sim.sweep.results`: the same schema and metadata, so
``sweep report``, ``sweep best``, ``--verify`` and ``sweep export`` read it) with three more
columns: ``trial`` (Optuna's trial number), ``trial_state`` (``COMPLETE`` or ``FAIL``: no ok case
in some condition) and ``trial_feasible`` (within every limit). Trial ``t`` holds cases
``t * per_trial .. (t + 1) * per_trial - 1`` (conditions, then realisations, in the sweep's
order). A trial that repeats an earlier trial's design is not run again: the sampler is told the
earlier values and its rows are copies with ``status`` ``repeat`` (so a report counts each design
once). The metadata key ``ride_sim.optimise`` (JSON) holds the settings and the best trials.

Each told trial's rows are at once a part file in ``RESULT.parquet.parts/`` (as ``sweep run``'s
chunks, :mod:`ride_sim.sweep.results`), merged into the result when the study is done. A study
interrupted or stopped by an error keeps them, and ``--resume`` completes it by replay: the
seeded sampler, asked the same batches and told the same values, asks the same trials, so a
trial whose rows are stored (with the same design, state and feasibility) is told the values of
its stored rows rather than run; only the missing trials run, and the result equals an
uninterrupted run's. A stored trial that differs from the replayed one (another seed, sampler,
batch, objectives, limits or sweep file) is refused, nothing deleted.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence, TextIO

from ride_sim.core.errors import ConfigError, one_line
from ride_sim.sweep.results import ResultStore
from ride_sim.sweep.spec import (  # noqa: F401 (the settings are the spec's optimise: section)
    DEFAULT_BATCH, DEFAULT_OBJECTIVES, DEFAULT_TRIALS, LIMIT_COLUMNS, SAMPLERS, Case, OptimiseSettings,
    SweepSpec, is_limit_key, parse_settings,
)

#: A Dask task's result is awaited at most this long (s) before the run is given up.
TASK_TIMEOUT_S = 3600.0


def settings_for(
    spec: SweepSpec, trials: int | None = None, seed: int | None = None
) -> OptimiseSettings:
    """The file's settings (defaults without ``optimise:``) with ``--trials`` / ``--seed`` applied;
    objectives and limits checked against the result's columns (the sweep's models).

    Raises:
        ConfigError: ``--trials`` below 1, ``--seed`` below 0, an objective the result has no
            column for.
    """
    base = spec.optimise or OptimiseSettings()
    if trials is not None and trials < 1:
        raise ConfigError(f"must be >= 1, got {trials}", key="--trials")
    if seed is not None and seed < 0:
        raise ConfigError(f"must be >= 0, got {seed}", key="--seed")
    settings = replace(
        base,
        trials=base.trials if trials is None else int(trials),
        seed=base.seed if seed is None else int(seed),
    )
    from ride_sim.sweep.results import schema_for

    names = set(schema_for(spec).names)
    for name in settings.objectives:
        if name not in names:
            raise ConfigError(
                f"no column '{name}' in this sweep's result (its models have no such element)",
                source=spec.source,
                key="optimise.objectives",
            )
    return settings


# -- designs on the cluster ------------------------------------------------------------------------


def design_cases(spec: SweepSpec, values: dict[str, Any], first_case_id: int) -> list[Case]:
    """One design on every condition and road realisation of ``spec``, as ``sweep run`` builds its
    cases (:meth:`SweepSpec.iter_cases`: conditions in order, realisations innermost).

    Args:
        spec: the sweep file.
        values: a value for every design axis (axis key -> value).
        first_case_id: the first case's number; the others follow it.

    Returns:
        ``len(spec.conditions) * spec.realisations`` cases.
    """
    ordered = {k: values[k] for k in spec.axis_keys}
    cases = []
    case_id = first_case_id
    for c, cond in enumerate(spec.conditions):
        at = {**ordered, **spec.condition_values(c)}
        scn = spec.scenario_for(ordered, 0)
        scn = replace(
            scn,
            road=cond.road,
            speed_m_s=cond.speed_m_s if cond.speed_m_s is not None else scn.speed_m_s,
        )
        for r in range(spec.realisations):
            cases.append(
                Case(
                    case_id,
                    {**at, "condition": c, "weight": cond.weight, "realisation": r},
                    replace(scn, road_seed=spec.base.road_seed + r),
                )
            )
            case_id += 1
    return cases


def cases_per_design(spec: SweepSpec) -> int:
    return len(spec.conditions) * spec.realisations


def aggregate_rows(
    spec: SweepSpec, rows: list[dict[str, Any]], schema: Any, columns: Sequence[str]
) -> dict[str, float]:
    """The aggregate over the conditions of ``columns`` for the rows of one design, by the code of
    ``sweep report`` (:func:`ride_sim.sweep.report.designs_of`, the file's ``aggregate``); NaN for
    every column when the design has no ok case in some condition."""
    import pyarrow as pa

    from ride_sim.sweep.report import METRICS, designs_of

    table = pa.Table.from_pylist(rows, schema=schema)
    d = designs_of(table, spec, extra=[c for c in columns if c not in METRICS])
    if d.n != 1:
        return {c: math.nan for c in columns}
    return {c: float(d.metrics[c][0]) for c in columns}


class DesignRunner:
    """Runs the cases of designs on a Dask client (one task per design and condition) or in this
    process; the rows come back in case order whatever order the tasks finish in."""

    def __init__(self, spec: SweepSpec, client: Any | None = None):
        self.spec, self.client = spec, client

    def run(self, designs: Sequence[tuple[dict[str, Any], int]]) -> list[list[dict[str, Any]]]:
        """Rows of each design (``(values, first_case_id)``), in the order given."""
        from ride_sim.sweep.evaluate import run_chunk

        per = self.spec.realisations
        chunked = []
        for values, first in designs:
            cases = design_cases(self.spec, values, first)
            chunked.append([cases[i : i + per] for i in range(0, len(cases), per)])
        if self.client is None:
            return [[row for chunk in chunks for row in run_chunk(chunk)] for chunks in chunked]
        futures = [
            [self.client.submit(run_chunk, chunk, pure=False) for chunk in chunks]
            for chunks in chunked
        ]
        try:
            done = [
                [row for fut in futs for row in fut.result(timeout=TASK_TIMEOUT_S)]
                for futs in futures
            ]
        finally:
            for futs in futures:
                for fut in futs:
                    fut.release()
        return done


@contextlib.contextmanager
def design_runner(
    spec: SweepSpec, *, scheduler: str | None, n_workers: int | None, serial: bool
) -> Iterator[tuple[DesignRunner, str]]:
    """A :class:`DesignRunner` on the sweep's cluster (:func:`ride_sim.sweep.cluster.dask_client`:
    an existing scheduler, or a LocalCluster), or in this process (``serial``); and where it
    runs."""
    if serial:
        yield DesignRunner(spec), "serial, in process"
        return
    from ride_sim.sweep.cluster import dask_client, wait_for_workers
    from ride_sim.sweep.evaluate import warm_up

    with dask_client(scheduler, n_workers) as connection:
        wait_for_workers(connection.client, connection.where.removeprefix("scheduler "))
        connection.client.run(warm_up)
        yield DesignRunner(spec, connection.client), connection.where


# -- the study -------------------------------------------------------------------------------------


class TrialStore(ResultStore):
    """A sweep result with the trial columns (and a sample's, for Sobol: ``extra_fields``) and one
    more metadata entry (``meta_key``: JSON of ``info``).

    Its ``ride_sim.sweep_digest`` is not the sweep file's: its case ids number trials (or
    samples), not the file's cases, so ``sweep run --resume`` refuses it as another sweep's
    result rather than taking its rows for the file's cases of the same numbers.
    """

    def __init__(self, out: Path, spec: SweepSpec, extra_fields: Sequence[Any], meta_key: str):
        super().__init__(out, spec)
        for f in extra_fields:
            self.schema = self.schema.append(f)
        self.meta_key = meta_key
        self.info: dict[str, Any] = {}

    def metadata(self) -> dict[bytes, bytes]:
        meta = super().metadata()
        meta[self.meta_key.encode()] = json.dumps(self.info, sort_keys=True, default=str).encode()
        meta[b"ride_sim.sweep_digest"] = self.digest().encode()
        return meta

    def finalise(self, *, keep_old: bool = True, rows_per_group: int = 0) -> int:
        """Merge the existing ``out`` (with ``keep_old``: a resumed study) and the parts into
        ``out``, one row per case id (trial or sample), in id order.

        The sweep's own merge keeps only rows that are cases of the sweep file (by content key);
        a trial's design is drawn by the sampler, not one of the file's cases, so its rows are
        merged by their numbering instead (the first row of an id: ``out``'s, then the parts' in
        name order). ``rows_per_group`` is accepted for the base class's signature and unused.

        Args:
            keep_old: keep the rows of an existing ``out`` (False: replace it).
            rows_per_group: unused.

        Returns:
            The rows written.
        """
        import numpy as np
        import pyarrow as pa
        import pyarrow.parquet as pq

        tables = [pq.read_table(path).cast(self.schema) for path in self._sources(keep_old)]
        table = pa.concat_tables(tables) if tables else self.schema.empty_table()
        ids = np.asarray(table.column("case_id").to_numpy())
        _, first = np.unique(ids, return_index=True)  # one row per id, sorted by id
        table = table.take(pa.array(first)).replace_schema_metadata(self.metadata())
        tmp = self.out.with_name("." + self.out.name + ".tmp")
        pq.write_table(table, tmp)
        os.replace(tmp, self.out)
        self.clear()
        return table.num_rows

    def digest(self) -> str:
        """SHA-256 of the sweep file's digest and ``meta_key``."""
        import hashlib

        return hashlib.sha256(f"{self.spec.digest}:{self.meta_key}".encode()).hexdigest()


def trial_fields() -> list[Any]:
    import pyarrow as pa

    return [
        pa.field("trial", pa.int64()),
        pa.field("trial_state", pa.string()),
        pa.field("trial_feasible", pa.bool_()),
    ]


def search_space(spec: SweepSpec) -> dict[str, Any]:
    """Optuna distributions of the design axes: a range continuous (log with ``scale: log``), a list
    categorical. ConfigError when the file has no design axis."""
    from optuna.distributions import CategoricalDistribution, FloatDistribution

    if not spec.axes:
        raise ConfigError("no design axes: nothing to optimise", source=spec.source, key="axes")
    space: dict[str, Any] = {}
    for a in spec.axes:
        if a.is_range:
            space[a.key] = FloatDistribution(float(a.low), float(a.high), log=a.scale == "log")
        else:
            space[a.key] = CategoricalDistribution(list(a.values))
    return space


@dataclass
class OptimiseSummary:
    """What one ``sweep optimise`` did."""

    trials: int = 0
    states: dict[str, int] = field(default_factory=dict)
    feasible: int = 0
    repeats: int = 0
    best: list[dict[str, Any]] = field(default_factory=list)  # feasible Pareto-optimal trials
    where: str = ""
    wall_s: float = 0.0
    rows: int = 0
    resumed: int = 0  # trials taken from the earlier run's rows (``--resume``), not run again
    kept: int = 0  # trials whose rows are in ``out`` or its parts (all of them once finished)


class StudyStopped(RuntimeError):
    """A study stopped by an error after some trials: their rows are kept for ``--resume``."""


class StudyInterrupted(KeyboardInterrupt):
    """A study interrupted (SIGINT) after some trials: their rows are kept for ``--resume``."""


def _sampler(settings: OptimiseSettings) -> Any:
    """TPE (multivariate; it reads the trials' constraints) or random search, seeded."""
    import warnings

    import optuna

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        if settings.sampler == "random":
            return optuna.samplers.RandomSampler(seed=settings.seed)
        return optuna.samplers.TPESampler(seed=settings.seed, multivariate=True)


@dataclass
class StoredTrial:
    """One trial's rows found by ``--resume`` (in case order) and the file that holds them."""

    number: int
    rows: list[dict[str, Any]]
    path: Path


def _refuse(out: Path, text: str) -> ConfigError:
    return ConfigError(f"'{out}': {text}: use --overwrite to start again, or another --out",
                       key="--resume")


def stored_trials(store: TrialStore, per: int, trials: int) -> dict[int, StoredTrial]:
    """The trials an earlier run of the study left in ``out`` and its parts, for ``--resume``.

    A finished result (a study extended to more trials) must carry the study's digest
    (:meth:`TrialStore.digest`), a part the sweep file's (:attr:`SweepSpec.digest`); every
    file must have the study's columns. A trial in several files is taken from the first
    (``out``, then the parts in name order), as :meth:`TrialStore.finalise` takes its rows.

    Args:
        store: the study's store.
        per: cases per trial (:func:`cases_per_design`).
        trials: the study's trials: a stored trial numbered ``trials`` or more is refused.

    Returns:
        Trial number -> its rows; the numbers are ``0 .. k - 1``.

    Raises:
        ConfigError: a file of another sweep file or study, or of other columns; a trial whose
            rows are not its ``per`` cases; trials that are not ``0 .. k - 1``; more than
            ``trials`` trials. Nothing is deleted.
    """
    import pyarrow.parquet as pq

    from ride_sim.sweep.results import read_metadata

    out = store.out
    found: dict[int, StoredTrial] = {}
    for path in store._sources(keep_old=True):
        meta = read_metadata(path)
        if path == out and "ride_sim.optimise" not in meta:
            raise _refuse(out, "it is not the result of a `sweep optimise` study (another "
                               "command's result)")
        if meta.get("ride_sim.sweep_digest") != (store.digest() if path == out
                                                 else store.spec.digest):
            names = pq.read_schema(path).names
            numbers = (pq.read_table(path, columns=["trial"]).column(0).to_pylist()
                       if "trial" in names else [])
            first = min((t for t in numbers if t is not None), default=None)
            which = f"trial {first}" if first is not None else "the first trial"
            raise _refuse(out, f"{which} of the earlier run ('{path}') is of another sweep file "
                               "(its base, axes, conditions or realisations differ)")
        store._check_columns(path, True)  # (a part of `sweep run` has no trial column)
        mine: dict[int, list[dict[str, Any]]] = {}
        for row in pq.read_table(path).cast(store.schema).to_pylist():
            mine.setdefault(row["trial"], []).append(row)
        for number, rows in sorted(mine.items(), key=lambda kv: (kv[0] is None, kv[0] or 0)):
            ids = sorted(r["case_id"] for r in rows)
            if number is None or number < 0 or ids != list(range(number * per, (number + 1) * per)):
                raise _refuse(out, f"'{path}' holds rows of trial {number} that are not its "
                                   f"{per} case(s) (another sweep file, or edited)")
            if number not in found:
                found[number] = StoredTrial(number, sorted(rows, key=lambda r: r["case_id"]), path)
    missing = next((t for t in range(len(found)) if t not in found), None)
    if missing is not None:
        raise _refuse(out, f"the rows of trial {missing} are missing, those of trial "
                           f"{max(found)} are there (a file removed, or edited)")
    if len(found) > trials:
        raise _refuse(out, f"it holds {len(found)} trials, more than the {trials} of this study "
                           f"(--trials {len(found)} or more resumes it)")
    return found


class _LazyRunner:
    """A :func:`design_runner` started when the first design has to run (a resume whose trials
    are all stored, or that is refused, starts no cluster)."""

    def __init__(self, stack: contextlib.ExitStack, spec: SweepSpec,
                 on_start: Callable[[str], None], **options: Any):
        self.stack, self.spec, self.on_start, self.options = stack, spec, on_start, options
        self.runner: DesignRunner | None = None
        self.where = ""

    def run(self, designs: Sequence[tuple[dict[str, Any], int]]) -> list[list[dict[str, Any]]]:
        if not designs:
            return []
        if self.runner is None:
            started = design_runner(self.spec, **self.options)
            self.runner, self.where = self.stack.enter_context(started)
            self.on_start(self.where)
        return self.runner.run(designs)


def run_optimise(spec: SweepSpec, out: Path, settings: OptimiseSettings, *,
                 scheduler: str | None = None, n_workers: int | None = None,
                 serial: bool = False, resume: bool = False, overwrite: bool = False,
                 stream: TextIO | None = sys.stderr,
                 on_batch: Callable[[int], None] | None = None) -> OptimiseSummary:
    """Run the study (see the module docstring) and write its trials' rows to ``out``.

    Every trial's rows are a part file (:meth:`TrialStore.write_part`) as soon as it is told,
    and the parts are merged into ``out`` when the study is done. An interrupted or failed study
    keeps its parts; ``resume`` completes it by replay: the seeded sampler, asked the same
    batches, asks the same trials, and a trial whose rows are stored (with the same design) is
    told the values of those rows instead of running again; only the missing trials run. So a
    resumed study's rows and best trials equal an uninterrupted run's. A finished ``out`` is
    resumed the same way (more ``--trials`` extend it).

    Args:
        spec: the checked sweep file (:func:`ride_sim.sweep.check.load_sweep`).
        out: the result file (``.parquet``); its parts are in ``out.parts/``.
        settings: :func:`settings_for`.
        scheduler: an existing Dask scheduler (``tcp://HOST:PORT``), else a LocalCluster.
        n_workers: the LocalCluster's worker processes (default one per core).
        serial: no Dask: every case in this process (the same trials).
        resume: complete the study whose rows ``out`` and its parts hold (without them: run).
        overwrite: start again (earlier parts deleted; ``out`` replaced when done).
        stream: progress lines (None: quiet).
        on_batch: called with the trials done after each batch (tests).

    Returns:
        The summary: trial states, feasible trials, the best trials.

    Raises:
        ConfigError: ``out`` or parts exist without ``resume`` / ``overwrite``; both given; a file
            without design axes; with ``resume``, stored rows that are not this study's (see
            :func:`stored_trials`) or a stored trial that differs from the replayed one (its
            design, state or feasibility: another seed, sampler, batch, objectives, limits or
            sweep file). Nothing is deleted then.
        StudyInterrupted: SIGINT (a KeyboardInterrupt); the trials told are kept in the parts.
        StudyStopped: any other error during the study (a lost worker, a timeout); the trials
            told are kept in the parts.
    """
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    if resume and overwrite:
        raise ConfigError("--resume completes the study, --overwrite replaces it: give one",
                          key="--resume")
    store = TrialStore(out, spec, trial_fields(), "ride_sim.optimise")
    if store.has_state() and not (resume or overwrite):
        what = (f"'{out}' exists" if out.exists()
                else f"the parts of an interrupted study are in '{store.parts}'")
        raise ConfigError(f"{what} (use --resume to complete it, or --overwrite)", key="--out")
    per = cases_per_design(spec)
    stored = stored_trials(store, per, settings.trials) if resume else {}
    study = _Study(spec, settings, store, stored)
    summary = study.summary
    summary.kept = len(stored)
    t0 = time.perf_counter()
    if overwrite:
        store.clear()
    resumed = f"; {len(stored)} from the earlier run's rows" if stored else ""
    _say(stream, f"ride-sim: optimise '{spec.name}': {settings.trials} trial(s) of "
                 f"{study.per} case(s), {len(settings.objectives)} objective(s), "
                 f"{len(study.limits)} constraint(s), batches of {settings.batch}{resumed}")
    try:
        with contextlib.ExitStack() as stack:
            runner = _LazyRunner(stack, spec,
                                 lambda where: _say(stream, f"ride-sim: optimise: on {where}"),
                                 scheduler=scheduler, n_workers=n_workers, serial=serial)
            while summary.trials < settings.trials:
                study.batch(runner, min(settings.batch, settings.trials - summary.trials))
                _say(stream, f"ride-sim: optimise: {summary.trials}/{settings.trials} trials")
                if on_batch is not None:
                    on_batch(summary.trials)
            where = runner.where or "nothing run: every trial from the earlier run's rows"
        summary.where = where
        summary.best = best_trials(study.study, settings, spec)
        if resume and len(stored) == settings.trials and not store.part_files():
            summary.rows = settings.trials * per  # a finished result, resumed: nothing to write
        else:
            store.info = {"settings": asdict(settings),
                          "directions": ["minimize"] * len(settings.objectives),
                          "constraints": dict(study.limits), "cases_per_trial": study.per,
                          "states": summary.states, "feasible": summary.feasible,
                          "best": summary.best, "optuna": optuna.__version__, "where": where}
            store.run_info = {"mode": "optimise", "where": where, "resumed": summary.resumed,
                              "wall_s": round(time.perf_counter() - t0, 3)}
            summary.rows = store.finalise(keep_old=resume)
    except ConfigError:
        raise  # a refusal of the stored rows: they stay as they are
    except MemoryError:
        raise  # (the command's own line says what to make smaller; the parts are kept)
    except KeyboardInterrupt:
        raise StudyInterrupted(_kept(summary, settings, store, "interrupted")) from None
    except Exception as exc:
        why = f"stopped by {type(exc).__name__}: {one_line(exc)[:300]}"
        raise StudyStopped(_kept(summary, settings, store, why)) from exc
    summary.wall_s = time.perf_counter() - t0
    return summary


def _kept(summary: OptimiseSummary, settings: OptimiseSettings, store: TrialStore,
          why: str) -> str:
    """The one line of a study that did not finish: what is kept, and that --resume completes
    it."""
    where = f"'{store.parts}'" if store.part_files() else f"'{store.out}'"
    kept = (f"the rows of its {summary.kept} trial(s) done are kept in {where}" if summary.kept
            else "no trial was done")
    return (f"optimise {why} after {summary.kept} of {settings.trials} trials: {kept}; rerun "
            "with --resume to complete the study")


def _say(stream: TextIO | None, text: str) -> None:
    if stream is not None:
        stream.write(text + "\n")
        stream.flush()


class _Study:
    """The Optuna study of one ``sweep optimise``: asks a batch, runs it, tells it in order.

    ``stored`` trials (``--resume``) are checked against the replayed ones and told the values
    of their stored rows; they are neither run nor written again.
    """

    def __init__(self, spec: SweepSpec, settings: OptimiseSettings, store: TrialStore,
                 stored: dict[int, StoredTrial] | None = None):
        import optuna

        self.spec, self.settings, self.store = spec, settings, store
        self.stored = stored or {}
        self.space = search_space(spec)
        self.limits = dict(spec.limits)
        self.columns = list(dict.fromkeys([*settings.objectives, *self.limits]))
        self.study = optuna.create_study(directions=["minimize"] * len(settings.objectives),
                                         sampler=_sampler(settings), study_name=spec.name)
        self.per = cases_per_design(spec)
        self.summary = OptimiseSummary()
        # design -> (its first trial, its rows, objective values (None: failed), limit margins)
        self.seen: dict[tuple, tuple[int, list, list[float] | None, dict[str, float]]] = {}

    def _key(self, trial: Any) -> tuple:
        return tuple(trial.params[k] for k in self.spec.axis_keys)

    def batch(self, runner: Any, n: int) -> None:
        """Ask ``n`` trials, run the designs not run (nor stored) before, tell every trial in
        trial order."""
        asked = [self.study.ask(self.space) for _ in range(n)]
        # a stored trial's design is known; the stored trials come first (0 .. k - 1)
        known = set(self.seen)
        new: dict[tuple, Any] = {}
        for trial in asked:
            if trial.number in self.stored:
                self._check_design(trial, self.stored[trial.number])
                known.add(self._key(trial))
            elif self._key(trial) not in known:
                new.setdefault(self._key(trial), trial)
        results = runner.run([({k: t.params[k] for k in self.spec.axis_keys}, t.number * self.per)
                              for t in new.values()])
        fresh = dict(zip(new, results))
        for trial in asked:
            self._tell(trial, fresh.pop(self._key(trial), None))
        self.summary.trials += n

    def _check_design(self, trial: Any, stored: StoredTrial) -> None:
        """ConfigError naming the first axis whose stored value is not the replayed trial's."""
        for k in self.spec.axis_keys:
            have, want = stored.rows[0][k], trial.params[k]
            if have != want:
                raise _refuse(self.store.out, f"trial {trial.number} of the earlier run has "
                                              f"{k} = {have!r}, the replayed study asks {want!r} "
                                              "(another seed, sampler, batch, objectives, limits "
                                              "or sweep file)")

    def _tell(self, trial: Any, rows: list[dict[str, Any]] | None) -> None:
        """Tell ``trial`` its objectives and constraints (``rows``: its cases; None: stored, or a
        repeat of an earlier trial's design) and write its rows (unless stored)."""
        import optuna

        key = self._key(trial)
        stored = self.stored.get(trial.number)
        repeat_of = self.seen[key][0] if key in self.seen else None
        if repeat_of is not None:  # told the earlier values; its rows are copies, `repeat`
            first, rows, values, margins = self.seen[key]
            self.summary.repeats += 1
            out_rows = [{**r, "case_id": trial.number * self.per + i, "status": "repeat",
                         "message": f"the design of trial {first}"} for i, r in enumerate(rows)]
        else:
            if stored is not None:
                rows = stored.rows
            assert rows is not None, "a new design's rows"
            agg = aggregate_rows(self.spec, rows, self.store.schema, self.columns)
            values = [agg[o] for o in self.settings.objectives]
            margins = {k: agg[k] - v for k, v in self.limits.items()}  # feasible: all <= 0
            if not all(math.isfinite(v) for v in [*values, *margins.values()]):
                values = None
            self.seen[key] = (trial.number, rows, values, margins)
            out_rows = rows
        feasible = values is not None and all(m <= 0 for m in margins.values())
        state = "COMPLETE" if values is not None else "FAIL"
        if stored is not None:
            self._check_stored(trial.number, stored, repeat_of, state, feasible)
        if values is not None:
            for k, m in margins.items():  # Optuna's constraints: TPE and best_trials read them
                trial.set_constraint(k, m)
            self.study.tell(trial, values)
        else:
            self.study.tell(trial, state=optuna.trial.TrialState.FAIL)
        self.summary.states[state] = self.summary.states.get(state, 0) + 1
        self.summary.feasible += feasible
        if stored is not None:
            self.summary.resumed += 1
            return
        self.store.write_part([{**r, "trial": trial.number, "trial_state": state,
                                "trial_feasible": feasible} for r in out_rows])
        self.summary.kept += 1

    def _check_stored(self, number: int, stored: StoredTrial, repeat_of: int | None,
                      state: str, feasible: bool) -> None:
        """ConfigError when a stored trial is not what the replay would write: a repeat of
        another trial's design where the replay runs it (or the reverse), another state or
        feasibility."""
        have = stored.rows[0]
        messages = {r["message"] if r["status"] == "repeat" else None for r in stored.rows}
        want = {f"the design of trial {repeat_of}" if repeat_of is not None else None}
        what = None
        if messages != want:
            shown = ", ".join(sorted(m or "its own cases" for m in messages))
            what = (f"rows of {shown}, the replay's of "
                    f"{next(iter(want)) or 'its own cases'}")
        elif (have["trial_state"], have["trial_feasible"]) != (state, feasible):
            what = (f"state {have['trial_state']} (feasible {have['trial_feasible']}), the "
                    f"replay's {state} (feasible {feasible})")
        if what:
            raise _refuse(self.store.out, f"trial {number} of the earlier run has {what} "
                                          "(other objectives, aggregate, limits or sweep file)")


def best_trials(study: Any, settings: OptimiseSettings, spec: SweepSpec) -> list[dict[str, Any]]:
    """The feasible Pareto-optimal trials (one objective: the best feasible one and its ties), in
    trial order, each design once (its first trial: later ones are its repeats):
    ``{"trial", "params", "values"}`` each (Optuna's ``best_trials`` leaves infeasible trials
    out)."""
    out, designs = [], set()
    for t in sorted(study.best_trials, key=lambda t: t.number):
        params = {k: t.params[k] for k in spec.axis_keys}
        if tuple(params.values()) in designs:
            continue
        designs.add(tuple(params.values()))
        out.append({"trial": t.number, "params": params,
                    "values": dict(zip(settings.objectives, t.values))})
    return out
