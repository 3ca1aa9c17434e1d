"""Mission figures (paper Figures 9, 14-17) and ``report.html``.

Everything here works on a :class:`~deploy.history.MissionHistory`, plain arrays collected by
the mission from the blackboard records, so the same report can be rebuilt from a replayed
recording. Figures are
drawn with matplotlib's object API (:class:`matplotlib.figure.Figure`, no pyplot), which renders
to PNG without selecting a backend: importing this module changes nothing global.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import LightSource
from matplotlib.figure import Figure
from matplotlib.patches import Ellipse
from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

from deploy.history import MissionHistory

#: DACLE's thresholds drawn on the timeline (paper §4.2: confirm above, discard below).
CONFIRM_P, DISCARD_P = 0.9, 0.2
_DPI = 110


_STATUS_COLOURS = {
    "confirmed": "tab:red",
    "discarded": "tab:gray",
    "tentative": "tab:orange",
    "merged": "tab:purple",
}


def _ellipse(ax: Axes, mean: np.ndarray, cov: np.ndarray, colour: str, n_std: float = 3.0):
    """The ``n_std``-sigma ellipse of the horizontal part of ``cov``."""
    vals, vecs = np.linalg.eigh(np.asarray(cov, dtype=float)[:2, :2])
    vals = np.clip(vals, 0.0, None)
    angle = np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1]))
    width, height = 2 * n_std * np.sqrt(vals[1]), 2 * n_std * np.sqrt(vals[0])
    ax.add_patch(
        Ellipse(mean[:2], width, height, angle=angle, fill=False, color=colour, linewidth=1.5)
    )


def nice_length(span: float) -> float:
    """A round scale-bar length (1, 2 or 5 × 10^k) near a fifth of ``span``.

    Examples
    --------
    >>> nice_length(1000.0), nice_length(37.0)
    (200.0, 5.0)
    """
    target = max(span, 1e-9) / 5.0
    k = np.floor(np.log10(target))
    for m in (5.0, 2.0, 1.0):
        if m * 10**k <= target:
            return float(m * 10**k)
    return float(10**k)


def _scale_bar(ax: Axes, length: float, label: str, *, colour: str = "black") -> None:
    bar = AnchoredSizeBar(
        ax.transData, length, label, "lower left", pad=0.5, color=colour, frameon=True,
        size_vertical=length / 40, fontproperties={"size": 11},
    )  # fmt: skip
    bar.patch.set_alpha(0.75)
    ax.add_artist(bar)


def _north_arrow(ax: Axes) -> None:
    ax.annotate(
        "N", xy=(0.94, 0.95), xytext=(0.94, 0.82), xycoords="axes fraction",
        ha="center", va="center", fontsize=14, fontweight="bold",
        arrowprops={"facecolor": "black", "width": 4, "headwidth": 12},
    )  # fmt: skip


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=_DPI)
    return path


def plot_grid_evolution(history: MissionHistory, path: Path, *, panels: int = 4) -> Path | None:
    """Figure 14: the fire-sensor probability grid at a few moments of the search."""
    if not history.grids:
        return None
    picks = np.unique(np.linspace(0, len(history.grids) - 1, panels).round().astype(int))
    fig = Figure(figsize=(4 * len(picks), 4.4), layout="constrained")
    axes = fig.subplots(1, len(picks), squeeze=False)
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
            ax.plot(fire[0], fire[1], "c+", markersize=12, markeredgewidth=2)
        ax.set_title(f"t = {g.t:.0f} s", fontsize=12)
        ax.set_xlabel("E (m)")
    axes[0, 0].set_ylabel("N (m)")
    fig.colorbar(im, ax=axes[0].tolist(), shrink=0.8, label="P(fire)")
    return _save(fig, path)


def plot_alarm_map(history: MissionHistory, path: Path) -> Path:
    """Figure 15 as a map: DEM hillshade, trajectories, alarms with 3σ ellipses, true fires,
    a scale bar and a north arrow (local ENU: north is up)."""
    fig = Figure(figsize=(8, 8), layout="constrained")
    ax = fig.subplots()
    if history.terrain is not None:
        t = history.terrain
        shade = LightSource(azdeg=315, altdeg=45).hillshade(
            np.flipud(t.heights), vert_exag=2.0, dx=t.resolution, dy=t.resolution
        )
        ax.imshow(shade, cmap="gray", extent=t.extent, origin="upper", alpha=0.8, zorder=0)
        levels = ax.contour(
            np.linspace(t.extent[0], t.extent[1], t.heights.shape[1]),
            np.linspace(t.extent[2], t.extent[3], t.heights.shape[0]),
            t.heights, levels=8, colors="saddlebrown", linewidths=0.5, alpha=0.6,
        )  # fmt: skip
        ax.clabel(levels, fontsize=7, fmt="%.0f m")
    for uav, trajectory in sorted(history.trajectories.items()):
        if len(trajectory):
            xy = trajectory.points
            ax.plot(xy[:, 0], xy[:, 1], linewidth=1.2, label=f"{uav} trajectory")
    for alarm_id, samples in sorted(history.alarms.items()):
        last = samples[-1]
        colour = _STATUS_COLOURS.get(last.status, "k")
        ax.plot(last.position[0], last.position[1], "o", color=colour, markersize=5)
        _ellipse(ax, last.position, last.cov, colour)
        ax.annotate(
            f"alarm {alarm_id}: {last.status}, p = {last.p:.2f}", last.position[:2],
            xytext=(6, 6), textcoords="offset points", fontsize=10, color=colour,
            bbox={"boxstyle": "round", "fc": "white", "alpha": 0.7, "lw": 0},
        )  # fmt: skip
    for k, fire in enumerate(history.true_fires):
        ax.plot(
            fire[0], fire[1], "*", color="gold", markeredgecolor="black", markersize=18,
            label="true fire" if k == 0 else None,
        )  # fmt: skip
    if history.area is not None:
        e0, e1, n0, n1 = history.area
        ax.plot([e0, e1, e1, e0, e0], [n0, n0, n1, n1, n0], "k--", linewidth=0.8, label="area")
    ax.set_aspect("equal")
    _zoom(ax, history)
    ax.set_xlabel("E (m, local frame)")
    ax.set_ylabel("N (m, local frame)")
    ax.set_title("Alarms (3σ ellipses), trajectories and true fires", fontsize=13)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", fontsize=9, framealpha=0.8)
    x0, x1 = ax.get_xlim()
    length = nice_length(x1 - x0)
    _scale_bar(ax, length, f"{length:g} m")
    _north_arrow(ax)
    return _save(fig, path)


def _zoom(ax: Axes, history: MissionHistory, margin: float = 0.12) -> None:
    """Frame the area, the trajectories and the alarms (not the DEM's outer margin)."""
    pts = [tr.points[:, :2] for tr in history.trajectories.values() if len(tr)]
    pts += [np.array([s[-1].position[:2] for s in history.alarms.values()])]
    pts += [np.asarray(f)[None, :2] for f in history.true_fires]
    if history.area is not None:
        e0, e1, n0, n1 = history.area
        pts.append(np.array([[e0, n0], [e1, n1]]))
    xy = np.concatenate([p.reshape(-1, 2) for p in pts]) if pts else np.zeros((0, 2))
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    if len(xy) < 1:
        return
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    pad = margin * max(float(np.max(hi - lo)), 20.0)
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)


def plot_alarm_timeline(history: MissionHistory, path: Path) -> Path:
    """Figure 17: each alarm's standard deviations and probability over time."""
    fig = Figure(figsize=(9, 6.5), layout="constrained")
    ax_std, ax_p = fig.subplots(2, 1, sharex=True)
    for alarm_id, samples in sorted(history.alarms.items()):
        t = np.array([s.t for s in samples])
        std = np.array([np.sqrt(np.clip(np.diag(s.cov), 0, None)) for s in samples])
        for axis, style in zip(range(3), ("-", "--", ":"), strict=True):
            ax_std.plot(t, std[:, axis], style, label=f"alarm {alarm_id} σ{'ENH'[axis]}")
        ax_p.plot(t, [s.p for s in samples], label=f"alarm {alarm_id}", linewidth=1.5)
    ax_std.set_ylabel("σ (m)")
    ax_std.set_yscale("log")
    ax_p.axhline(CONFIRM_P, color="tab:red", linewidth=1, linestyle="--")
    ax_p.axhline(DISCARD_P, color="tab:gray", linewidth=1, linestyle="--")
    ax_p.annotate(
        f"confirm (p ≥ {CONFIRM_P})", (1.0, CONFIRM_P), xycoords=("axes fraction", "data"),
        xytext=(-4, 3), textcoords="offset points", ha="right", fontsize=10, color="tab:red",
    )  # fmt: skip
    ax_p.annotate(
        f"discard (p ≤ {DISCARD_P})", (1.0, DISCARD_P), xycoords=("axes fraction", "data"),
        xytext=(-4, 3), textcoords="offset points", ha="right", fontsize=10, color="dimgray",
    )  # fmt: skip
    if history.alarms:
        ax_std.legend(fontsize=8, ncol=3)
        ax_p.legend(fontsize=9, loc="center left")
    ax_p.set_ylim(0, 1.02)
    ax_p.set_ylabel("p (fire)")
    ax_p.set_xlabel("mission time (s)")
    return _save(fig, path)


def save_image(image: np.ndarray, path: Path, *, gsd: float | None = None) -> Path:
    """An RGB (or grey) ``uint8`` image as PNG, with a ground scale bar when ``gsd`` (m/px)."""
    rgb = image if image.ndim == 3 else np.stack([image] * 3, axis=-1)
    h, w = rgb.shape[:2]
    fig = Figure(figsize=(min(10, max(4, w / 100)), min(10, max(4, w / 100)) * h / w))
    ax = fig.add_axes((0, 0, 1, 1))
    ax.imshow(rgb)
    ax.axis("off")
    if gsd is not None and gsd > 0:
        length_m = nice_length(w * gsd)
        _scale_bar(ax, length_m / gsd, f"≈ {length_m:g} m")
    return _save(fig, path)


def plot_frames(history: MissionHistory, path: Path, *, max_frames: int = 6) -> Path | None:
    """Figure 16: segmented frames with the alarms projected on them."""
    if not history.frames:
        return None
    frames = history.frames[:max_frames]
    cols = min(3, len(frames))
    rows = int(np.ceil(len(frames) / cols))
    fig = Figure(figsize=(4.6 * cols, 3.9 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (caption, image) in zip(axes.ravel(), frames, strict=False):
        ax.imshow(image, cmap=None if image.ndim == 3 else "gray")
        ax.set_title(caption, fontsize=12)
    return _save(fig, path)


def write_figures(out_dir: Path, history: MissionHistory) -> list[tuple[str, Path, str]]:
    """Every figure of the report: ``(title, path, caption)`` for those that could be drawn."""
    out_dir = Path(out_dir)
    figures = [
        (
            "Map of the mission (Figure 15)",
            plot_alarm_map(history, out_dir / "alarm_map.png"),
            "DEM hillshade with contour lines, each vehicle's trajectory, every alarm's final "
            "estimate with its horizontal 3σ ellipse (red confirmed, grey discarded, orange "
            "tentative) and the true fires (gold stars).",
        ),
        (
            "σ and p over time (Figure 17)",
            plot_alarm_timeline(history, out_dir / "timeline.png"),
            f"Each alarm's standard deviations (log scale) and fire probability; DACLE "
            f"confirms at p ≥ {CONFIRM_P} and discards at p ≤ {DISCARD_P}.",
        ),
        (
            "Grid evolution (Figure 14)",
            plot_grid_evolution(history, out_dir / "grid.png"),
            "The fire-sensor probability grid at moments of the search; cyan + = true fire.",
        ),
        (
            "Segmented frames (Figure 16)",
            plot_frames(history, out_dir / "frames.png"),
            "Heliv infrared frames: fire segmentation in red, final alarms as green crosses.",
        ),
    ]
    if history.mosaic is not None:
        scale = (
            f"scale bar from the reference image's ground resolution ({history.mosaic_gsd:.2f} "
            "m/px, approximate away from it)"
            if history.mosaic_gsd
            else "no ground scale known"
        )
        figures.append(
            (
                "Overview mosaic (Figure 9)",
                save_image(history.mosaic, out_dir / "mosaic.png", gsd=history.mosaic_gsd),
                f"Karma's overview images registered into one mosaic; {scale}.",
            )
        )
    return [(title, p, caption) for title, p, caption in figures if p is not None]


def write_report(
    out_dir: Path, summary: dict[str, Any], history: MissionHistory, videos: list[str]
) -> Path:
    """All figures plus ``report.html`` (:mod:`deploy.report_html`)."""
    from deploy.report_html import render_page

    history.settle(summary.get("alarms", []))
    figures = write_figures(out_dir, history)
    path = Path(out_dir) / "report.html"
    path.write_text(render_page(summary, figures, videos))
    return path
