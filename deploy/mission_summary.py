"""The parts of ``summary.json`` and of the printed table that need no running mission: value
rounding, the adaptive image channels' section (from the nodes' final counters) and the final
table in the layout of the paper's Table II. :class:`deploy.monitor.MissionMonitor` assembles
the summary with them; ``comets mission`` and ``comets launch`` print :func:`format_table`.
"""

from __future__ import annotations

from typing import Any

__all__ = ["format_table", "image_channel_summary", "to_mm", "to_ms"]


def to_mm(x: float) -> float:
    """Metres to mm resolution (what the estimates mean; no float noise in the file)."""
    return round(float(x), 3)


def to_ms(t: float) -> float:
    """Seconds to ms resolution."""
    return round(float(t), 3)


def image_channel_summary(stats: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """summary.json's ``image_channel``: per camera behind an adaptive image channel (paper
    §2.2, free-running runs), the vehicle's report (frames sent, acknowledged, lost, bytes,
    qualities / scales / crops used, delay p50 / p95 in mission s, goodput, state), what its
    AIIP received, and the control centre's rate commands for it."""
    out: dict[str, dict[str, Any]] = {}
    for s in stats.values():
        node = s.get("node")
        if isinstance(node, dict) and isinstance(node.get("image_channel"), dict):
            out.update({k: dict(v) for k, v in node["image_channel"].items()})
    for cam, entry in out.items():
        uav, c = cam.split("/", 1)
        aiip = (stats.get(f"aiip-{uav}-{c}") or {}).get("node") or {}
        entry["received"] = aiip.get("received")
        entry["bytes_received"] = aiip.get("bytes_received")
        ctrl = (stats.get("control") or {}).get("node") or {}
        commands = [x for x in ctrl.get("channel_commands", []) if f"{x['uav']}/{x['cam']}" == cam]
        entry["rate_commands"] = [
            {"t": to_ms(x["t"]), "max_period_s": to_ms(x["max_period"])} for x in commands
        ]
    return dict(sorted(out.items()))


def format_table(summary: dict[str, Any]) -> str:
    """The final table in the layout of the paper's Table II."""
    fires = summary["true_fires"]
    lines = [
        "true fire (E, N, H):  " + "; ".join(", ".join(f"{x:.2f}" for x in f) for f in fires),
        f"{'alarm':>5}  {'status':<10} {'p':>5}  {'estimate E, N, H (m)':<28} "
        f"{'σ E, N, H (m)':<20} {'error (m)':>9}",
    ]
    for a in summary["alarms"]:
        err = "-" if a["error_m"] is None else f"{a['error_m']:.2f}"
        lines.append(
            f"{a['id']:>5}  {a['status']:<10} {a['p']:>5.2f}  "
            f"{', '.join(f'{x:.2f}' for x in a['position']):<28} "
            f"{', '.join(f'{x:.2f}' for x in a['std']):<20} {err:>9}"
        )
    lines.append(
        f"simulated {summary['sim_time_s']:.0f} s in {summary['wall_time_s']:.1f} s "
        f"({summary['sim_time_s'] / max(summary['wall_time_s'], 1e-9):.1f}× real time)"
    )
    return "\n".join(lines)
