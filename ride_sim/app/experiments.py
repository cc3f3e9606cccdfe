"""The seed paper's experiments, rerun through the co-simulation (``ride-sim report seed``).

Each experiment of the seed's Tables 4-6 (:mod:`ride_sim.analysis.seed` holds the seed's numbers
and how ours are compared with them) runs through :func:`ride_sim.app.cosim.run` (the real road,
controller, plant and recorder nodes) for passive, the seed's gains (``pid_seed``) and the
project's own controllers; every number of the report is then read back from the bags by the
same analysis as ``ride-sim analyse``.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from ride_sim.app import cosim
from ride_sim.analysis import figures as fg
from ride_sim.analysis.report_run import analyse_run, unique_labels
from ride_sim.analysis.document import Document
from ride_sim.analysis.report_tables import Table, write_csvs
from ride_sim.analysis.report_transfer import road_speed
from ride_sim.analysis.rundata import load_run
from ride_sim.analysis.seed import (
    SEED_SOURCE,
    SEED_TABLE_4,
    SEED_TABLE_5,
    SEED_TABLE_6,
    Experiment,
    controller_assumptions,
    disagreements,
    iso_class_prediction,
    model_assumptions,
    road_assumptions,
    seed_comparison_table,
)
from ride_sim.core.errors import ConfigError, one_line
from ride_sim.core.files import write_text_atomic
from ride_sim.app.report import analyse_bags
from ride_sim.core.runconfig import RunConfig
from ride_sim.app.scenario import Scenario

DEFAULT_CONTROLLERS = ["passive", "pid_seed", "pid_tuned", "skyhook", "lqr"]


@dataclass
class SeedOptions:
    sine_duration_s: float = 5.0
    random_duration_s: float = 10.0
    random_road: str = "iso8608_C"
    controllers: list[str] = field(default_factory=lambda: list(DEFAULT_CONTROLLERS))
    rate_hz: float = 1000.0
    figures: bool = True
    # Lockstep waits for every command; the watchdog only decides when a silent controller counts
    # as lost. It must outlast a controller node's start on a loaded machine, which the automatic
    # lockstep watchdog (5 s, RunConfig.watchdog_s) does not always do, or an active run silently
    # turns passive (bench/DESIGN_NOTES.md, "Figures behind constants in the code"). The
    # watchdog changes no physics.
    watchdog_s: float = 30.0
    # the passive / semi-active / active table (ride_sim.app.hardware_comparison, the README's): its
    # run length (0: left out); 10 s gives the README's numbers
    hardware_duration_s: float = 10.0

    @classmethod
    def quick(cls) -> SeedOptions:
        return cls(sine_duration_s=1.5, random_duration_s=2.0, controllers=["passive", "pid_seed"],
                   hardware_duration_s=0.5)

    def experiments(self) -> list[Experiment]:
        return [
            Experiment("quarter_sine", "Table 4", "Quarter car, sinusoidal input (seed Table 4)", "quarter_car",
                       "seed_sine_bump", self.sine_duration_s, SEED_TABLE_4),
            Experiment("quarter_random", "Table 5", f"Quarter car, random input (seed Table 5), {self.random_road}",
                       "quarter_car", self.random_road, self.random_duration_s, SEED_TABLE_5),
            Experiment("half_sine", "Table 6", "Half car, sinusoidal input (seed Table 6)", "half_car",
                       "seed_sine_bump", self.sine_duration_s, SEED_TABLE_6),
        ]


@dataclass
class SeedResult:
    out: Path
    summary: str
    ok: bool
    files: list[Path] = field(default_factory=list)
    runs: dict = field(default_factory=dict)  # experiment key -> {controller: bag path | None}
    skipped: list[str] = field(default_factory=list)


def _same_run(bag: Path, config) -> bool:
    """A complete bag of exactly this configuration (model, road, controller and run settings)."""
    try:
        run = load_run(bag)
    except ConfigError:
        return False
    if run.problems or not run.summary:
        return False
    want = Scenario.from_config(config).document()
    keys = ("model_spec", "road_spec", "controller_spec", "ride_sim_version")
    mine = dict(run.document.get("run", {}), run_id="")
    return mine == dict(want["run"], run_id="") and all(run.document.get(k) == want.get(k) for k in keys)


#: what ``report seed`` takes, as measured on a 2-core machine (the README says the same)
MEASURED_TIME = "the full report took about 10 min on a 2-core machine, --quick about 80 s"


def run_experiments(out: Path, options: SeedOptions, *, reuse: bool = False, progress: bool = True,
                    stream=None) -> tuple[dict, list[str]]:
    """Run every experiment x controller through cosim.run; returns ({exp: {controller: bag}}, skipped)."""
    stream = stream or sys.stderr
    runs: dict[str, dict[str, Path | None]] = {}
    skipped: list[str] = []
    jobs = [(e, c) for e in options.experiments() for c in options.controllers]
    if progress:
        simulated = sum(float(e.duration_s) for e, _ in jobs)
        print(f"report seed: {len(jobs)} co-simulation runs, {simulated:g} s simulated in all; {MEASURED_TIME} "
              "(progress below, a line a run)", file=stream, flush=True)
    for n, (exp, controller) in enumerate(jobs, 1):
        bag = out / "bags" / exp.key / controller
        runs.setdefault(exp.key, {})[controller] = None
        try:
            config = RunConfig(model=exp.model, road=exp.road, controller=controller, duration_s=float(exp.duration_s),
                               rate_hz=float(options.rate_hz), mode="lockstep",
                               watchdog_timeout_s=float(options.watchdog_s))
            started = time.monotonic()
            if reuse and _same_run(bag, config):
                runs[exp.key][controller] = bag
                if progress:
                    print(f"[{n}/{len(jobs)}] {exp.key} {controller}: reusing {bag}", file=stream, flush=True)
                continue
            if progress:
                print(f"[{n}/{len(jobs)}] {exp.key} {controller}: {exp.model} on {exp.road}, {exp.duration_s:g} s ...",
                      end="", file=stream, flush=True)
            for attempt in (1, 2):
                outcome = cosim.run(config, bag, overwrite=True, progress=False)
                failsafe = int(outcome.plant.get("failsafe_steps") or 0) if controller != "passive" else 0
                why = list(outcome.problems) + ([f"{failsafe} fail-safe steps (controller absent)"] if failsafe else [])
                if not why:
                    break
                if progress:
                    print(f" incomplete ({why[0]})" + (", again ..." if attempt == 1 else ""), end="", file=stream,
                          flush=True)
            if progress:
                print(f" {time.monotonic() - started:.1f} s", file=stream, flush=True)
            if why:
                skipped.append(f"{exp.key} / {controller}: run incomplete twice, left out ({'; '.join(why)})")
                continue
            runs[exp.key][controller] = bag
        except ConfigError as exc:
            if progress:
                print(" not run", file=stream, flush=True)
            skipped.append(f"{exp.key} / {controller}: not run ({one_line(exc)})")
        except cosim.RunInterrupted as exc:
            if progress:
                print(" failed", file=stream, flush=True)
            skipped.append(f"{exp.key} / {controller}: run failed ({one_line(exc)})")
            if "Ctrl-C" in str(exc) or "SIGTERM" in str(exc):
                raise
    return runs, skipped


def report_seed(out: str | Path, options: SeedOptions | None = None, *, reuse: bool = False,
                progress: bool = True) -> SeedResult:
    """Run the experiments, analyse the bags and write ``seed_report.md`` / ``seed_report.html`` under ``out``."""
    options = options or SeedOptions()
    if not options.controllers or options.controllers[0] != "passive":
        raise ConfigError("the controllers must start with passive (the reference)", source="argument",
                          key="--controllers")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    runs, skipped = run_experiments(out, options, reuse=reuse, progress=progress)
    exps = options.experiments()
    results: dict[str, dict] = {}
    tables: list[Table] = []
    files: list[Path] = []
    assumptions: list[tuple[str, list[str]]] = []
    iso_table = None
    # per experiment: (title, [(figure path relative to out, caption)], problems)
    figure_sections: list[tuple[str, list[tuple[str, str]], list[str]]] = []
    for exp in exps:
        bags = {c: b for c, b in runs.get(exp.key, {}).items() if b is not None}
        if not bags:
            continue
        loaded = {c: load_run(b) for c, b in bags.items()}
        labels = dict(zip(loaded, unique_labels(list(loaded.values()))))
        analyses = {c: analyse_run(r, labels[c]) for c, r in loaded.items()}
        results[exp.key] = analyses
        # the full analysis of this experiment (every table, every figure)
        sub = out / exp.key
        full = analyse_bags([bags[c] for c in bags], sub, figures=options.figures,
                            title=f"ride-sim analysis: {exp.title}")
        files += full.files
        # the seed-style figures: passive vs pid_seed per segment (the seed's figures 7-16)
        if options.figures and "passive" in analyses and "pid_seed" in analyses:
            problems: list[str] = []
            pair = [analyses["passive"], analyses["pid_seed"]]
            figs = []
            try:
                figs = fg.time_histories(pair, out / "figures" / exp.key)
            except Exception as exc:  # noqa: BLE001
                problems.append(f"time histories failed: {one_line(exc)}")
            try:
                figs += fg.comfort_bars(list(analyses.values()), out / "figures" / exp.key)
            except Exception as exc:  # noqa: BLE001
                problems.append(f"comfort bars failed: {one_line(exc)}")
            try:
                f2, _ = fg.transmissibility(list(analyses.values()), out / "figures" / exp.key)
                figs += f2
            except Exception as exc:  # noqa: BLE001
                problems.append(f"transmissibility failed: {one_line(exc)}")
            figure_sections.append((exp.title, [(p.relative_to(out).as_posix(), cap) for p, cap in figs], problems))
            files += [p for p, _ in figs]
        # assumptions, from the stored specifications
        ref = analyses.get("passive") or next(iter(analyses.values()))
        lines = [(f"Run: {ref.document['run']['duration_s']:g} s at {ref.fs:g} Hz, lockstep (watchdog "
                 f"{ref.document['run']['watchdog_timeout_s']:g} s wall, so a slow start is not taken for a lost "
                 f"controller), actuator delay "
                 f"{ref.document['run']['actuator_delay_steps']} sample(s), linear tyres "
                 f"(tyre_lift_off {ref.document['run']['tyre_lift_off']}), bump stops {ref.document['run']['bump_stops']}; "
                 f"the measured output of every segment is its absolute vertical acceleration <body>.z.acc.")]
        lines += model_assumptions(ref.document) + road_assumptions(ref.document)
        for a in analyses.values():
            lines += controller_assumptions(a.document)
        assumptions.append((exp.title, lines))
        tables.append(seed_comparison_table(exp, analyses, "peak"))
        if exp.key == "quarter_random":  # the seed does not say whether Table 5 holds peaks or RMS values
            tables.append(seed_comparison_table(exp, analyses, "rms"))
        tables.append(seed_comparison_table(exp, analyses, "a_w", seed_values=False))
        if exp.key == "quarter_random" and "passive" in analyses:
            a = analyses["passive"]
            speed = road_speed(a.road_spec, a.document)
            iso_table = iso_class_prediction(a.model, speed, ["body", "seat", "head"])
            check = [f"{s}: run {a.segment(f'{s}.z')['rms']:.4g} m/s^2 RMS" for s in ("body", "seat", "head")]
            iso_table.notes.append(f"Consistency: our passive {a.document['road_spec'].get('class')} run ("
                                   f"{a.t_s.size / a.fs:g} s, one realisation): " + ", ".join(check)
                                   + "; compare the class row above.")
            tables.append(iso_table)
    text = disagreements(results, iso_table, options.random_road)
    hardware = None
    if options.hardware_duration_s > 0:
        from ride_sim.app.hardware_comparison import hardware_comparison

        hardware = hardware_comparison(duration_s=options.hardware_duration_s, rate_hz=options.rate_hz).table()
    elapsed = time.monotonic() - started
    # --- write: one document, rendered as Markdown and as HTML
    analysed = [e for e in exps if e.key in results]
    doc = Document("The seed paper's experiments, rerun through the co-simulation")
    doc.paragraph(f"Seed: {SEED_SOURCE} (Tables 4-6). Every run went through ride_sim.app.cosim.run (real road, "
                  "controller, plant and recorder nodes, lockstep); every number below is read back from the bags. "
                  "Nothing was adjusted to match the seed.")
    doc.paragraph(f"Controllers: {', '.join(options.controllers)}; bags under {out / 'bags'}; per-experiment analyses "
                  f"(all tables, CSV, figures) in {', '.join(e.key for e in analysed)}/analysis.html.")
    doc.section("Runs not made", skipped)
    doc.heading("Assumptions (read from the stored specifications in the bags)")
    for title, lines in assumptions:
        doc.heading(title, 3).bullets(lines)
    doc.heading("Seed tables next to ours")
    for table in tables:
        doc.table(table)
    doc.heading("Disagreements and their explanations").numbered(text)
    if hardware is not None:
        doc.heading("Passive, semi-active and active suspension (the README's table)").table(hardware)
    if figure_sections:
        doc.heading("Figures (passive vs pid_seed time histories as the seed's figures 7-16; comfort; "
                    "transmissibility)")
        for title, figs, problems in figure_sections:
            doc.heading(title, 3).figures(figs)
            if problems:
                doc.bullets(problems)
    doc.links("Per-experiment analyses: ", [(f"{e.key}/analysis.html", e.title) for e in analysed])
    doc.paragraph(f"Report made in {elapsed:.0f} s.")
    write_text_atomic(out / "seed_report.md", doc.markdown())
    files += write_csvs(tables + ([hardware] if hardware is not None else []), out)
    write_text_atomic(out / "seed_report.html", doc.html())
    files += [out / "seed_report.md", out / "seed_report.html"]
    summary = "\n\n".join(t.markdown() for t in tables if t.name.endswith("_peak"))
    summary += "\n\nDisagreements:\n" + "\n".join(f"{i}. {s}" for i, s in enumerate(text, 1))
    if skipped:
        summary += "\n\nNot run:\n" + "\n".join(f"- {s}" for s in skipped)
    summary += f"\n\nwrote {out / 'seed_report.md'}, {out / 'seed_report.html'} ({len(files)} files) in {elapsed:.0f} s"
    ok = bool(results) and all("passive" in r for r in results.values())
    return SeedResult(out, summary, ok, files, runs, skipped)

