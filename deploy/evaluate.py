"""``comets evaluate``: Monte Carlo over randomized scenarios, with the mission's metrics.

Each run is a full ``comets mission`` (embedded, in lockstep) on a variant of the base scenario
(:func:`uav_sim.randomize.randomized_scenario`: fire and distractor placement, wind, sun, noise
streams). Per run, a true fire counts as *detected* when a confirmed alarm lies within
``match_radius`` m of it (horizontally); a confirmed alarm farther than that from every fire is a
*false confirmation*. The error of a detected fire is the horizontal distance of its alarm; the
run is *NEES-consistent* when that error lies inside the 95 % bound of the alarm's own horizontal
covariance (χ² with 2 degrees of freedom: eᵀ C⁻¹ e ≤ 5.991).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from deploy.mission import Mission, MissionOptions
from uav_sim.randomize import randomized_scenario
from uav_sim.scenario import Scenario, load_scenario

CHI2_2DOF_95 = 5.991


@dataclass
class RunOutcome:
    seed: int
    fires: int
    detected: int
    false_confirmations: int
    errors_m: list[float] = field(default_factory=list)
    consistent: list[bool] = field(default_factory=list)
    confirm_times_s: list[float] = field(default_factory=list)
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0


def score_run(summary: dict[str, Any], match_radius: float = 10.0) -> RunOutcome:
    """The metrics of one mission summary (module docstring)."""
    fires = np.asarray(summary["true_fires"], dtype=float).reshape(-1, 3)
    confirmed = [a for a in summary["alarms"] if a["status"] == "confirmed"]
    out = RunOutcome(summary["seed"], len(fires), 0, 0)
    out.sim_time_s, out.wall_time_s = summary["sim_time_s"], summary["wall_time_s"]
    confirm_t = {e["alarm"]: e["t"] for e in summary["events"] if e["type"] == "confirmed"}
    used: set[int] = set()
    for fire in fires:
        best, best_d = None, np.inf
        for a in confirmed:
            d = float(np.hypot(*(np.asarray(a["position"][:2]) - fire[:2])))
            if d < best_d:
                best, best_d = a, d
        if best is None or best_d > match_radius:
            continue
        used.add(best["id"])
        out.detected += 1
        out.errors_m.append(best_d)
        e = np.asarray(best["position"][:2]) - fire[:2]
        cov = np.asarray(best["cov"], dtype=float)[:2, :2]
        out.consistent.append(bool(e @ np.linalg.solve(cov, e) <= CHI2_2DOF_95))
        if best["id"] in confirm_t:
            out.confirm_times_s.append(float(confirm_t[best["id"]]))
    out.false_confirmations = sum(1 for a in confirmed if a["id"] not in used)
    return out


def aggregate(outcomes: list[RunOutcome]) -> dict[str, Any]:
    """``metrics.json``: the issue's keys, plus per-run details."""
    fires = sum(o.fires for o in outcomes)
    errors = [e for o in outcomes for e in o.errors_m]
    consistent = [c for o in outcomes for c in o.consistent]
    times = [t for o in outcomes for t in o.confirm_times_s]

    def stat(values: list[float], q: float) -> float | None:
        return None if not values else float(np.percentile(values, q))

    return {
        "runs": len(outcomes),
        "detection_rate": (sum(o.detected for o in outcomes) / fires) if fires else None,
        "false_confirmations": sum(o.false_confirmations for o in outcomes),
        "median_error_m": stat(errors, 50),
        "p95_error_m": stat(errors, 95),
        "nees_consistency": (sum(consistent) / len(consistent)) if consistent else None,
        "median_time_to_confirm_s": stat(times, 50),
        "per_run": [o.__dict__ for o in outcomes],
    }


def evaluate(
    runs: int,
    seed: int = 0,
    *,
    scenario: str | Scenario = "lousa",
    out: Path | None = None,
    max_sim_time: float = 1800.0,
    observe_time: float = 60.0,
    on_run: Callable[[int, RunOutcome], None] | None = None,
) -> dict[str, Any]:
    """Run ``runs`` randomized missions (seeded by ``seed``) and aggregate their metrics."""
    if runs < 1:
        raise ValueError(f"runs must be at least 1, got {runs}")
    base = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    root = np.random.SeedSequence(seed)
    outcomes = []
    for i, child in enumerate(root.spawn(runs)):
        variant = randomized_scenario(base, np.random.default_rng(child))
        run_dir = None if out is None else Path(out) / f"run-{i:03d}"
        opts = MissionOptions(
            scenario=variant,
            out=run_dir,
            max_sim_time=max_sim_time,
            observe_time=observe_time,
            record=False,
            report=False,
            progress=None,
        )
        mission = Mission(opts)
        if run_dir is None:  # keep nothing on disk but the metrics
            import tempfile

            with tempfile.TemporaryDirectory() as tmp:
                mission.out = Path(tmp)
                summary = mission.run()
        else:
            summary = mission.run()
        outcome = score_run(summary)
        outcomes.append(outcome)
        if on_run is not None:
            on_run(i, outcome)
    metrics = aggregate(outcomes)
    metrics["seed"] = seed
    metrics["scenario"] = base.name
    if out is not None:
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    return metrics
