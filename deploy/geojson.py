"""Alarms as GeoJSON (RFC 7946): WGS84 longitude/latitude, for GIS tools.

Positions inside the project are local ENU metres from the mission's UTM origin
(DESIGN.md §4); here they become UTM (origin + offset) and then WGS84 through pyproj.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from pyproj import Transformer


def utm_epsg(zone: int, *, north: bool = True) -> int:
    """EPSG code of WGS84 / UTM ``zone`` (326xx north, 327xx south)."""
    if not 1 <= int(zone) <= 60:
        raise ValueError(f"UTM zone must be 1..60, got {zone}")
    return (32600 if north else 32700) + int(zone)


def enu_to_wgs84(
    enu: np.ndarray, origin_utm: tuple[float, float], zone: int, *, north: bool = True
) -> np.ndarray:
    """Local ENU points ``(N, ≥2)`` → ``(N, 2)`` longitude, latitude in degrees."""
    pts = np.atleast_2d(np.asarray(enu, dtype=np.float64))
    if pts.shape[1] < 2 or not np.all(np.isfinite(pts[:, :2])):
        raise ValueError("ENU points must be finite with at least east and north columns")
    to_wgs84 = Transformer.from_crs(utm_epsg(zone, north=north), 4326, always_xy=True)
    lon, lat = to_wgs84.transform(pts[:, 0] + origin_utm[0], pts[:, 1] + origin_utm[1])
    return np.column_stack([lon, lat])


def alarms_feature_collection(
    alarms: Iterable[Mapping[str, Any]],
    origin_utm: tuple[float, float],
    zone: int,
    *,
    north: bool = True,
) -> dict[str, Any]:
    """A FeatureCollection with one Point per alarm (summary.json's alarm records).

    Each alarm mapping needs ``position`` [E, N, H]; every other key goes to ``properties``,
    with the UTM easting/northing added. The point's third coordinate is the height (m), as
    RFC 7946 §3.1.1 allows.
    """
    alarms = list(alarms)
    features = []
    if alarms:
        enu = np.array([a["position"] for a in alarms], dtype=np.float64)
        lonlat = enu_to_wgs84(enu, origin_utm, zone, north=north)
        for alarm, (lon, lat), (e, n, h) in zip(alarms, lonlat, enu, strict=True):
            props = {k: v for k, v in alarm.items() if k != "position"}
            props["utm_e"] = float(e + origin_utm[0])
            props["utm_n"] = float(n + origin_utm[1])
            features.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "Point", "coordinates": [lon, lat, float(h)]},
                    "properties": props,
                }
            )
    return {"type": "FeatureCollection", "features": features}
