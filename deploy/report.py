"""Mission figures (paper Figures 9, 14-17) and ``report.html``.

Everything here works on a :class:`MissionHistory`, plain arrays collected by the mission from
the blackboard records, so the same report can be rebuilt from a replayed recording.
"""

from __future__ import annotations

import html
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # no screen on the machines this runs on
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Ellipse  # noqa: E402


@dataclass
class GridSnapshot:
    t: float
    probabilities: np.ndarray  # (rows, cols), row 0 at the south edge
    origin: tuple[float, float]  # E, N of the grid's south-west corner (m)
    resolution: float  # m per cell


@dataclass
class AlarmSample:
    t: float
    position: np.ndarray
    cov: np.ndarray
    p: float
    status: str


@dataclass
class MissionHistory:
    """What the report draws: the mission's evolution, in world ENU metres."""

    true_fires: list[np.ndarray] = field(default_factory=list)
    grids: list[GridSnapshot] = field(default_factory=list)
    alarms: dict[int, list[AlarmSample]] = field(default_factory=dict)
    trajectories: dict[str, list[np.ndarray]] = field(default_factory=dict)
    frames: list[tuple[str, np.ndarray]] = field(default_factory=list)  # (caption, RGB image)
    mosaic: np.ndarray | None = None

    def add_alarm(self, alarm_id: int, sample: AlarmSample) -> None:
        self.alarms.setdefault(alarm_id, []).append(sample)

    def add_pose(self, uav: str, position: np.ndarray) -> None:
        self.trajectories.setdefault(uav, []).append(np.asarray(position, dtype=float))


_STATUS_COLOURS = {
    "confirmed": "tab:red",
    "discarded": "tab:gray",
    "merged": "tab:gray",
    "tentative": "tab:orange",
}


def _ellipse(ax: plt.Axes, mean: np.ndarray, cov: np.ndarray, colour: str, n_std: float = 3.0):
    """The ``n_std``-sigma ellipse of the horizontal part of ``cov``."""
    vals, vecs = np.linalg.eigh(np.asarray(cov, dtype=float)[:2, :2])
    vals = np.clip(vals, 0.0, None)
    angle = np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1]))
    width, height = 2 * n_std * np.sqrt(vals[1]), 2 * n_std * np.sqrt(vals[0])
    ax.add_patch(
        Ellipse(mean[:2], width, height, angle=angle, fill=False, color=colour, linewidth=1.2)
    )


def plot_grid_evolution(history: MissionHistory, path: Path, *, panels: int = 4) -> Path | None:
    """Figure 14: the fire-sensor probability grid at a few moments of the search."""
    if not history.grids:
        return None
    picks = np.unique(np.linspace(0, len(history.grids) - 1, panels).round().astype(int))
    fig, axes = plt.subplots(1, len(picks), figsize=(4 * len(picks), 4.2), squeeze=False)
    for ax, i in zip(axes[0], picks, strict=True):
        g = history.grids[i]
        rows, cols = g.probabilities.shape
        extent = (
            g.origin[0],
            g.origin[0] + cols * g.resolution,
            g.origin[1],
            g.origin[1] + rows * g.resolution,
        )
        im = ax.imshow(
            g.probabilities, origin="lower", extent=extent, vmin=0, vmax=1, cmap="inferno"
        )
        for fire in history.true_fires:
            ax.plot(fire[0], fire[1], "c+", markersize=10)
        ax.set_title(f"t = {g.t:.0f} s")
        ax.set_xlabel("E (m)")
    axes[0, 0].set_ylabel("N (m)")
    fig.colorbar(im, ax=axes[0].tolist(), shrink=0.8, label="P(fire)")
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_alarm_map(history: MissionHistory, path: Path) -> Path:
    """Figure 15: trajectories, final alarms with 3σ ellipses, and the true fires."""
    fig, ax = plt.subplots(figsize=(7, 7))
    for uav, points in sorted(history.trajectories.items()):
        if points:
            xy = np.asarray(points)
            ax.plot(xy[:, 0], xy[:, 1], linewidth=0.8, label=uav)
    for alarm_id, samples in sorted(history.alarms.items()):
        last = samples[-1]
        colour = _STATUS_COLOURS.get(last.status, "k")
        ax.plot(last.position[0], last.position[1], "o", color=colour, markersize=4)
        _ellipse(ax, last.position, last.cov, colour)
        ax.annotate(f"{alarm_id}: {last.status} p={last.p:.2f}", last.position[:2], fontsize=7)
    for fire in history.true_fires:
        ax.plot(fire[0], fire[1], "k*", markersize=12, label="true fire")
    ax.set_aspect("equal")
    ax.set_xlabel("E (m)")
    ax.set_ylabel("N (m)")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize=8)
    ax.set_title("Alarms (3σ ellipses), trajectories and the true fire")
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_alarm_timeline(history: MissionHistory, path: Path) -> Path:
    """Figure 17: each alarm's standard deviations and probability over time."""
    fig, (ax_std, ax_p) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for alarm_id, samples in sorted(history.alarms.items()):
        t = np.array([s.t for s in samples])
        std = np.array([np.sqrt(np.clip(np.diag(s.cov), 0, None)) for s in samples])
        for axis, style in zip(range(3), ("-", "--", ":"), strict=True):
            ax_std.plot(t, std[:, axis], style, label=f"{alarm_id} σ{'ENH'[axis]}")
        ax_p.plot(t, [s.p for s in samples], label=f"alarm {alarm_id}")
    ax_std.set_ylabel("σ (m)")
    ax_std.set_yscale("log")
    if history.alarms:
        ax_std.legend(fontsize=6, ncol=3)
        ax_p.legend(fontsize=7)
    ax_p.axhline(0.9, color="tab:red", linewidth=0.6)
    ax_p.axhline(0.2, color="tab:gray", linewidth=0.6)
    ax_p.set_ylabel("p")
    ax_p.set_xlabel("mission time (s)")
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def save_image(image: np.ndarray, path: Path) -> Path:
    """An RGB (or grey) ``uint8`` image as PNG."""
    plt.imsave(path, image if image.ndim == 3 else np.stack([image] * 3, axis=-1))
    return path


def plot_frames(history: MissionHistory, path: Path, *, max_frames: int = 6) -> Path | None:
    """Figure 16: segmented frames with the alarms projected on them."""
    if not history.frames:
        return None
    frames = history.frames[:max_frames]
    fig, axes = plt.subplots(1, len(frames), figsize=(3.6 * len(frames), 3.2), squeeze=False)
    for ax, (caption, image) in zip(axes[0], frames, strict=True):
        ax.imshow(image, cmap=None if image.ndim == 3 else "gray")
        ax.set_title(caption, fontsize=8)
        ax.axis("off")
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def write_report(
    out_dir: Path, summary: dict[str, Any], history: MissionHistory, videos: list[str]
) -> Path:
    """All figures plus ``report.html`` tying them to the summary table (Table II layout)."""
    out_dir = Path(out_dir)
    figures = [
        ("Grid evolution (Figure 14)", plot_grid_evolution(history, out_dir / "grid.png")),
        ("Alarm map (Figure 15)", plot_alarm_map(history, out_dir / "alarm_map.png")),
        ("σ and p over time (Figure 17)", plot_alarm_timeline(history, out_dir / "timeline.png")),
        ("Segmented frames (Figure 16)", plot_frames(history, out_dir / "frames.png")),
    ]
    if history.mosaic is not None:
        figures.append(
            ("Overview mosaic (Figure 9)", save_image(history.mosaic, out_dir / "mosaic.png"))
        )
    rows = "".join(
        "<tr>"
        + "".join(
            f"<td>{html.escape(str(v))}</td>"
            for v in (
                a["id"],
                a["status"],
                f"{a['p']:.3f}",
                ", ".join(f"{x:.2f}" for x in a["position"]),
                ", ".join(f"{x:.2f}" for x in a["std"]),
                "—" if a["error_m"] is None else f"{a['error_m']:.2f}",
                ", ".join(a["sources"]),
            )
        )
        + "</tr>"
        for a in summary.get("alarms", [])
    )
    images = "".join(
        f"<h2>{html.escape(title)}</h2><img src='{p.name}' style='max-width:100%'>"
        for title, p in figures
        if p is not None
    )
    links = "".join(f"<li><a href='{html.escape(v)}'>{html.escape(v)}</a></li>" for v in videos)
    scenario = html.escape(str(summary.get("scenario")))
    sim_s, wall_s = summary.get("sim_time_s", 0), summary.get("wall_time_s", 0)
    page = f"""<!doctype html>
<html><head><meta charset="utf-8"><title>COMETS-PS mission {scenario}</title>
<style>body{{font-family:sans-serif;margin:2em}}td,th{{border:1px solid #ccc;padding:4px 8px}}
table{{border-collapse:collapse}}</style></head><body>
<h1>Mission {scenario}, seed {summary.get("seed")}</h1>
<p>Simulated {sim_s:.0f} s in {wall_s:.1f} s of wall time.
True fires (E, N, H): {html.escape(json.dumps(summary.get("true_fires", [])))}</p>
<table><tr><th>alarm</th><th>status</th><th>p</th><th>position E, N, H (m)</th>
<th>σ E, N, H (m)</th><th>error (m)</th><th>sources</th></tr>{rows}</table>
{images}
<h2>Stabilized observation sequences</h2><ul>{links}</ul>
<p>Also here: <a href="summary.json">summary.json</a>, <a href="alarms.geojson">alarms.geojson</a>,
<a href="recording.mcap">recording.mcap</a>.</p>
</body></html>
"""
    path = out_dir / "report.html"
    path.write_text(page)
    return path
