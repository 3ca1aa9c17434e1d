"""``report.html``: the mission's results for a fire officer, one self-contained page.

Confirmed fires come first, in WGS84 latitude/longitude (decimal degrees and degrees-minutes-
seconds) and UTM with their 1σ in metres, then every alarm, the true fires (simulation), the
figures with captions, the stabilized videos (H.264, played in the page) and the raw outputs.
"""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any

import numpy as np

from deploy.geojson import enu_to_wgs84

_CSS = """
body{font-family:system-ui,sans-serif;margin:1.5em auto;max-width:1100px;padding:0 1em;
line-height:1.4;color:#222}
h1{margin-bottom:.2em}h2{margin-top:1.6em;border-bottom:1px solid #ddd}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:4px 8px;
text-align:left}th{background:#f3f3f3}td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
.fire{background:#fff1f0}.note{color:#555;font-size:.92em}figure{margin:1em 0}
figure img{max-width:100%;border:1px solid #ddd}figcaption{font-size:.95em;color:#444}
video{max-width:100%;background:#000}.videos{display:flex;flex-wrap:wrap;gap:1em}
.videos figure{flex:1 1 320px}
"""


def dms(value: float, positive: str, negative: str) -> str:
    """Degrees as ``40°08'37.2"N``.

    Examples
    --------
    >>> dms(40.14367, "N", "S"), dms(-8.2413, "E", "W")
    ('40°08\\'37.2"N', '8°14\\'28.7"W')
    """
    hemi = positive if value >= 0 else negative
    v = abs(float(value))
    deg = int(v)
    minutes = (v - deg) * 60
    sec = round((minutes - int(minutes)) * 60, 1)
    minutes = int(minutes)
    if sec >= 60.0:
        sec, minutes = 0.0, minutes + 1
    if minutes >= 60:
        minutes, deg = 0, deg + 1
    return f"{deg}°{minutes:02d}'{sec:04.1f}\"{hemi}"


def _esc(v: Any) -> str:
    return html.escape(str(v))


def _num(v: Any, fmt: str = ".2f") -> str:
    return "—" if v is None else f"<td class='num'>{format(float(v), fmt)}</td>"


def _geo(summary: dict[str, Any], enu: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(lon/lat (N, 2), UTM (N, 2)) of local ENU points, from the summary's frame."""
    frame = summary.get("frame")
    if not frame or not len(enu):
        return None
    origin = tuple(frame["origin_utm"])
    north = frame.get("hemisphere", "N") == "N"
    lonlat = enu_to_wgs84(enu, origin, int(frame["utm_zone"]), north=north)
    return lonlat, enu[:, :2] + np.asarray(origin)


def _zone(summary: dict[str, Any]) -> str:
    frame = summary.get("frame") or {}
    return f"{frame.get('utm_zone', '?')}{frame.get('hemisphere', '')}"


def _location_rows(summary: dict[str, Any], alarms: list[dict[str, Any]]) -> str:
    enu = np.array([a["position"] for a in alarms], dtype=float).reshape(-1, 3)
    geo = _geo(summary, enu)
    rows = []
    for k, a in enumerate(alarms):
        std = a.get("std", [None] * 3)
        if geo is not None:
            lon, lat = geo[0][k]
            e, n = geo[1][k]
            where = (
                f"<td class='num'>{lat:.6f}, {lon:.6f}<br><small>{dms(lat, 'N', 'S')} "
                f"{dms(lon, 'E', 'W')}</small></td>"
                f"<td class='num'>{_esc(_zone(summary))}<br>{e:.1f} E<br>{n:.1f} N</td>"
            )
        else:
            where = "<td colspan='2'>(no geodetic frame in the summary)</td>"
        sigma = "—" if None in std else ", ".join(f"{float(x):.2f}" for x in std)
        horiz = "" if None in std else f"<br><small>horizontal {np.hypot(*std[:2]):.2f}</small>"
        err = a.get("error_m")
        rows.append(
            f"<tr class='{'fire' if a['status'] == 'confirmed' else ''}'>"
            f"<td>{_esc(a['id'])}</td><td>{_esc(a['status'])}<br>"
            f"<small>p = {float(a['p']):.3f}</small></td>{where}"
            f"<td class='num'>{float(a['position'][2]):.1f}</td>"
            f"<td class='num'>{sigma}{horiz}</td>"
            + ("<td>—</td>" if err is None else _num(err))
            + f"<td><small>{_esc(', '.join(a.get('sources', [])))}</small></td></tr>"
        )
    return "".join(rows)


_ALARM_HEAD = (
    "<tr><th>alarm</th><th>status</th><th>latitude, longitude (WGS84, °)</th>"
    "<th>UTM zone, E, N (m)</th><th>height (m)</th><th>σ E, N, H (m)</th>"
    "<th>error to true fire (m)</th><th>sources</th></tr>"
)


def _fires_table(summary: dict[str, Any]) -> str:
    fires = np.array(summary.get("true_fires", []), dtype=float).reshape(-1, 3)
    if not len(fires):
        return "<p>No fire in this scenario.</p>"
    geo = _geo(summary, fires)
    rows = []
    for k, (e, n, h) in enumerate(fires):
        where = ""
        if geo is not None:
            lon, lat = geo[0][k]
            ue, un = geo[1][k]
            where = (
                f"<td class='num'>{lat:.6f}</td><td class='num'>{lon:.6f}</td>"
                f"<td class='num'>{_esc(_zone(summary))} {ue:.1f} E {un:.1f} N</td>"
            )
        rows.append(
            f"<tr><td>{k + 1}</td><td class='num'>{e:.1f}, {n:.1f}</td>{where}"
            f"<td class='num'>{h:.1f}</td></tr>"
        )
    geo_head = "<th>latitude (°)</th><th>longitude (°)</th><th>UTM zone, E, N (m)</th>"
    return (
        "<table><tr><th>fire</th><th>local E, N (m)</th>"
        f"{geo_head if geo is not None else ''}<th>height (m)</th></tr>{''.join(rows)}</table>"
    )


def render_page(
    summary: dict[str, Any], figures: list[tuple[str, Path, str]], videos: list[str]
) -> str:
    """The page's HTML (module docstring)."""
    scenario = _esc(summary.get("scenario"))
    alarms = list(summary.get("alarms", []))
    confirmed = [a for a in alarms if a["status"] == "confirmed"]
    sim_s, wall_s = float(summary.get("sim_time_s", 0)), float(summary.get("wall_time_s", 0))
    frame = summary.get("frame") or {}
    if confirmed:
        fires = f"<table>{_ALARM_HEAD}{_location_rows(summary, confirmed)}</table>"
    else:
        fires = "<p><b>No fire confirmed.</b></p>"
    every = f"<table>{_ALARM_HEAD}{_location_rows(summary, alarms)}</table>" if alarms else ""
    figs = "".join(
        f"<h2>{_esc(title)}</h2><figure><img src='{_esc(p.name)}' alt='{_esc(title)}'>"
        f"<figcaption>{_esc(caption)}</figcaption></figure>"
        for title, p, caption in figures
    )
    clips = "".join(
        f"<figure><video src='{_esc(v)}' controls muted loop playsinline preload='auto'>"
        f"</video><figcaption>{_esc(v)}</figcaption></figure>"
        for v in videos
    )
    origin = frame.get("origin_utm")
    frame_note = (
        f"Local frame: east, north, up in metres from UTM zone {_esc(_zone(summary))} "
        f"E {origin[0]:.1f}, N {origin[1]:.1f} (EPSG:{_esc(frame.get('epsg'))}); heights above "
        f"the scenario DEM's vertical datum. σ is one standard deviation."
        if origin
        else "Positions in the mission's local ENU frame (m); σ is one standard deviation."
    )
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>COMETS-PS mission {scenario}</title>
<link rel="icon" href="data:,"><style>{_CSS}</style></head><body>
<h1>Fire report: mission {scenario}, seed {_esc(summary.get("seed"))}</h1>
<p>{len(confirmed)} fire(s) confirmed, {len(alarms)} alarm(s) in all. Simulated {sim_s:.0f} s
in {wall_s:.1f} s of wall time; the run ended: {_esc(summary.get("end", "?"))}.</p>
<h2>Confirmed fires</h2>{fires}
<p class="note">{frame_note}</p>
<h2>All alarms</h2>{every or "<p>No alarm was raised.</p>"}
<h2>True fires (simulation ground truth)</h2>{_fires_table(summary)}
{figs}
<h2>Stabilized observation sequences</h2>
<div class="videos">{clips or "<p>No observation sequence.</p>"}</div>
<h2>Files</h2><ul><li><a href="summary.json">summary.json</a> (all figures above, machine
readable)</li><li><a href="alarms.geojson">alarms.geojson</a> (GIS)</li>
<li><a href="recording.mcap">recording.mcap</a> (open in Foxglove; replay with
<code>comets replay</code>)</li></ul>
</body></html>
"""
