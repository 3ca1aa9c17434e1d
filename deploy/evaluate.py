"""``comets evaluate``: Monte Carlo over randomized scenarios, with the mission's metrics.

Each run is a full ``comets mission`` (embedded, in lockstep) on a variant of the base scenario
(:func:`uav_sim.randomize.randomized_scenario`, whose docstring is the distribution). Per run:

* a true fire is *detected* when a confirmed alarm lies within ``match_radius`` m of it
  (horizontally) at the end; its error is that distance, and it is *NEES-consistent* when the
  error lies inside the 95 % bound of the alarm's own horizontal covariance (χ² with 2 degrees
  of freedom: eᵀ C⁻¹ e ≤ 5.991); its *time to confirm* is the confirmation's time minus the
  fire's start;
* a *false confirmation* is a confirmed alarm farther than ``match_radius`` from every fire at
  the end; a *transient false confirmation* is an alarm that was published ``confirmed`` at a
  position farther than that from every fire at *any* time (so a ghost confirmed for 10 s and
  later discarded counts);
* a missed fire gets one cause, checked in this order: ``still_tentative`` (an alarm within
  ``match_radius`` is still tentative), ``discarded_by_cameras`` (one was discarded),
  ``in_another_region`` (the fire sensor's grid stood above its alarm threshold at the fire's
  place after the fire started, yet no alarm came near it: the cells joined another alarm's
  region, docs/dacle.md), ``started_after_last_look`` (the grid never changed at the fire's
  place after the fire started), ``never_sensed`` (no alarm ever came near it).
"""

from __future__ import annotations

import json
import math
import multiprocessing
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

CHI2_2DOF_95 = 5.991
SMALL_FIRE_RADIUS = 0.6  # m: the "small fire" class
MISS_CAUSES = (
    "still_tentative",
    "discarded_by_cameras",
    "in_another_region",
    "started_after_last_look",
    "never_sensed",
)


@dataclass
class RunOutcome:
    seed: int
    fires: int
    detected: int
    false_confirmations: int
    transient_false_confirmations: int = 0
    small_fires: int = 0
    small_detected: int = 0
    misses: dict[str, int] = field(default_factory=dict)
    errors_m: list[float] = field(default_factory=list)
    consistent: list[bool] = field(default_factory=list)
    confirm_times_s: list[float] = field(default_factory=list)
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    end: str = ""


def _dist(a: Any, fire: np.ndarray) -> float:
    return float(np.hypot(*(np.asarray(a, dtype=float)[:2] - fire[:2])))


def score_run(
    summary: dict[str, Any],
    match_radius: float = 10.0,
    *,
    fire_info: list[dict[str, float]] | None = None,
    history: Any = None,
) -> RunOutcome:
    """The metrics of one mission (module docstring).

    ``fire_info`` gives each true fire's ``radius`` and ``start`` (s); ``history`` is the run's
    :class:`deploy.report.MissionHistory` (alarm samples over time, grid snapshots), needed
    for the transient false confirmations and the causes of misses.
    """
    fires = np.asarray(summary["true_fires"], dtype=float).reshape(-1, 3)
    info = fire_info or [{"radius": math.inf, "start": 0.0} for _ in fires]
    confirmed = [a for a in summary["alarms"] if a["status"] == "confirmed"]
    out = RunOutcome(summary["seed"], len(fires), 0, 0)
    out.sim_time_s, out.wall_time_s = summary["sim_time_s"], summary["wall_time_s"]
    out.end = str(summary.get("end", ""))
    out.misses = dict.fromkeys(MISS_CAUSES, 0)
    confirm_t = {e["alarm"]: e["t"] for e in summary["events"] if e["type"] == "confirmed"}
    used: set[int] = set()
    for fire, fi in zip(fires, info, strict=True):
        small = fi["radius"] <= SMALL_FIRE_RADIUS
        out.small_fires += small
        best, best_d = None, np.inf
        for a in confirmed:
            d = _dist(a["position"], fire)
            if d < best_d:
                best, best_d = a, d
        if best is None or best_d > match_radius:
            out.misses[_miss_cause(summary, fire, fi, match_radius, history)] += 1
            continue
        used.add(best["id"])
        out.detected += 1
        out.small_detected += small
        out.errors_m.append(best_d)
        e = np.asarray(best["position"][:2]) - fire[:2]
        cov = np.asarray(best["cov"], dtype=float)[:2, :2]
        out.consistent.append(bool(e @ np.linalg.solve(cov, e) <= CHI2_2DOF_95))
        if best["id"] in confirm_t:
            out.confirm_times_s.append(float(confirm_t[best["id"]]) - fi["start"])
    out.false_confirmations = sum(1 for a in confirmed if a["id"] not in used)
    out.transient_false_confirmations = _transient_false(summary, fires, match_radius, history)
    return out


def _far(position: Any, fires: np.ndarray, radius: float) -> bool:
    return all(_dist(position, f) > radius for f in fires)


def _transient_false(
    summary: dict[str, Any], fires: np.ndarray, radius: float, history: Any
) -> int:
    """Alarms confirmed, at some time, farther than ``radius`` from every fire."""
    ghosts = {a["id"] for a in summary["alarms"] if a["status"] == "confirmed"}
    ghosts = {i for i in ghosts if _far(_alarm(summary, i)["position"], fires, radius)}
    if history is not None:
        for aid, samples in history.alarms.items():
            if any(s.status == "confirmed" and _far(s.position, fires, radius) for s in samples):
                ghosts.add(aid)
    return len(ghosts)


def _alarm(summary: dict[str, Any], aid: int) -> dict[str, Any]:
    return next(a for a in summary["alarms"] if a["id"] == aid)


def _miss_cause(
    summary: dict[str, Any], fire: np.ndarray, fi: dict[str, float], radius: float, history: Any
) -> str:
    passed = set()
    if history is not None:  # alarms that passed near it at some time
        for aid, samples in history.alarms.items():
            if any(_dist(s.position, fire) <= radius for s in samples):
                passed.add(aid)
    near = [
        a for a in summary["alarms"] if a["id"] in passed or _dist(a["position"], fire) <= radius
    ]
    statuses = {a["status"] for a in near}
    if "tentative" in statuses:
        return "still_tentative"
    if "discarded" in statuses:
        return "discarded_by_cameras"
    above = None if history is None else history.grid_changes.last_above(fire)
    if above is not None and above >= fi["start"]:
        return "in_another_region"
    last = _last_look(history, fire)
    if last is not None and last < fi["start"]:
        return "started_after_last_look"
    return "never_sensed"


def _last_look(history: Any, fire: np.ndarray) -> float | None:
    """The last grid snapshot time at which the fire sensor's belief changed at ``fire``."""
    return None if history is None else history.grid_changes.last_change(fire)


def aggregate(outcomes: list[RunOutcome]) -> dict[str, Any]:
    """``metrics.json``: the issue's keys, plus per-run details."""
    fires = sum(o.fires for o in outcomes)
    small = sum(o.small_fires for o in outcomes)
    errors = [e for o in outcomes for e in o.errors_m]
    consistent = [c for o in outcomes for c in o.consistent]
    times = [t for o in outcomes for t in o.confirm_times_s]

    def stat(values: list[float], q: float) -> float | None:
        return None if not values else float(np.percentile(values, q))

    return {
        "runs": len(outcomes),
        "fires": fires,
        "detection_rate": (sum(o.detected for o in outcomes) / fires) if fires else None,
        "small_fires": small,
        "small_fire_detection_rate": (
            (sum(o.small_detected for o in outcomes) / small) if small else None
        ),
        "false_confirmations": sum(o.false_confirmations for o in outcomes),
        "transient_false_confirmations": sum(o.transient_false_confirmations for o in outcomes),
        "misses": {c: sum(o.misses.get(c, 0) for o in outcomes) for c in MISS_CAUSES},
        "median_error_m": stat(errors, 50),
        "p95_error_m": stat(errors, 95),
        "nees_consistency": (sum(consistent) / len(consistent)) if consistent else None,
        "median_time_to_confirm_s": stat(times, 50),
        "p95_time_to_confirm_s": stat(times, 95),
        "per_run": [o.__dict__ for o in outcomes],
    }


@dataclass(frozen=True)
class EvalSettings:
    """What every run of one evaluation shares (times in simulated seconds)."""

    max_sim_time: float = 2400.0
    observe_time: float = 60.0
    patrol_budget: float = 1600.0
    revisit_period: float = 800.0
    keep: bool = False  # keep each run's folder (summary.json, alarms.geojson) under out


def _run_indexed(job: tuple[int, np.random.SeedSequence, Any, EvalSettings, Path | None]):
    return job[0], run_one(*job)


def run_one(
    index: int, child: np.random.SeedSequence, base: Any, settings: EvalSettings, out: Path | None
) -> RunOutcome:
    """One randomized mission, scored (runs in a worker process with ``--jobs``)."""
    from dataclasses import replace

    from deploy.mission import Mission, MissionOptions
    from uav_sim.randomize import randomized_scenario

    latest = max(0.0, settings.patrol_budget - settings.revisit_period)
    variant = randomized_scenario(base, np.random.default_rng(child), latest_start=latest)
    variant = replace(
        variant, patrol_budget=settings.patrol_budget, revisit_period=settings.revisit_period
    )
    run_dir = None if out is None or not settings.keep else Path(out) / f"run-{index:03d}"
    opts = MissionOptions(
        scenario=variant,
        out=run_dir,
        max_sim_time=settings.max_sim_time,
        observe_time=settings.observe_time,
        record=False,
        report=False,
        progress=None,
    )
    mission = Mission(opts)
    with tempfile.TemporaryDirectory() as tmp:
        if run_dir is None:  # keep nothing on disk but the metrics
            mission.out = Path(tmp)
        summary = mission.run()
    info = [{"radius": f.radius, "start": f.start} for f in variant.fires]
    history = None if mission.monitor is None else mission.monitor.history
    return score_run(summary, fire_info=info, history=history)


def evaluate(
    runs: int,
    seed: int = 0,
    *,
    scenario: Any = "lousa",
    out: Path | None = None,
    settings: EvalSettings | None = None,
    jobs: int = 1,
    on_run: Callable[[int, RunOutcome], None] | None = None,
) -> dict[str, Any]:
    """Run ``runs`` randomized missions (seeded by ``seed``) and aggregate their metrics.

    ``jobs`` > 1 runs missions in that many worker processes (spawned: each mission has its
    own blackboard sessions and threads); the result does not depend on ``jobs``.
    """
    from uav_sim.scenario import Scenario, load_scenario

    if runs < 1:
        raise ValueError(f"runs must be at least 1, got {runs}")
    if jobs < 1:
        raise ValueError(f"jobs must be at least 1, got {jobs}")
    settings = settings or EvalSettings()
    base = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    children = np.random.SeedSequence(seed).spawn(runs)
    outcomes: list[RunOutcome | None] = [None] * runs

    def done(i: int, outcome: RunOutcome) -> None:
        outcomes[i] = outcome
        if out is not None:  # metrics so far: an evaluation cut short still says what it saw
            _write(out, _metrics(outcomes, seed, base.name, settings, runs))
        if on_run is not None:
            on_run(i, outcome)

    if jobs == 1:
        for i, child in enumerate(children):
            done(i, run_one(i, child, base, settings, out))
    else:
        ctx = multiprocessing.get_context("spawn")
        work = [(i, child, base, settings, out) for i, child in enumerate(children)]
        # leaving the pool terminates its workers, on an error or an interrupt too: an
        # evaluation stopped by Ctrl-C or SIGTERM leaves no mission running behind it
        with ctx.Pool(processes=jobs) as pool:
            for i, outcome in pool.imap_unordered(_run_indexed, work):
                done(i, outcome)
    metrics = _metrics(outcomes, seed, base.name, settings, runs)
    if out is not None:
        _write(out, metrics)
    return metrics


def _metrics(
    outcomes: list[RunOutcome | None], seed: int, name: str, settings: EvalSettings, runs: int
) -> dict[str, Any]:
    metrics = aggregate([o for o in outcomes if o is not None])
    metrics["runs_requested"] = runs
    metrics["completed_runs"] = [i for i, o in enumerate(outcomes) if o is not None]
    metrics["seed"] = seed
    metrics["scenario"] = name
    metrics["settings"] = settings.__dict__
    return metrics


def _write(out: Path, metrics: dict[str, Any]) -> None:
    Path(out).mkdir(parents=True, exist_ok=True)
    tmp = Path(out) / "metrics.json.tmp"
    tmp.write_text(json.dumps(metrics, indent=2) + "\n")
    tmp.replace(Path(out) / "metrics.json")
