"""Alarms as GeoJSON (RFC 7946): WGS84 longitude/latitude, for GIS tools.

Positions inside the project are local ENU metres from the mission's UTM origin
(docs/geometry.md); here they become UTM (origin + offset) and then WGS84 through pyproj.

Heights: RFC 7946 §4 defines a position's third element as the height above the WGS84
ellipsoid. The project's heights are above the scenario DEM's vertical datum (for real DEMs an
orthometric datum, for generated relief an arbitrary one), and turning them into ellipsoidal
heights needs a geoid model (e.g. EGM2008) that pyproj fetches as a separate grid file, which a
machine without network does not have. So the points carry no height (two coordinates, valid
RFC 7946), and the datum height goes into the properties as ``height_m`` with
``height_datum`` saying what it is above.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from pyproj import Transformer

#: What ``height_m`` is above (module docstring).
HEIGHT_DATUM = "scenario DEM vertical datum (not the WGS84 ellipsoid)"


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
    with the UTM easting/northing, the EPSG code and the height above the DEM datum
    (``height_m``) added. Points have no third coordinate (module docstring).
    """
    alarms = list(alarms)
    features = []
    if alarms:
        enu = np.array([a["position"] for a in alarms], dtype=np.float64)
        lonlat = enu_to_wgs84(enu, origin_utm, zone, north=north)
        for alarm, (lon, lat), (e, n, h) in zip(alarms, lonlat, enu, strict=True):
            props = {k: v for k, v in alarm.items() if k not in ("position", "lat", "lon")}
            props["utm_e"] = round(float(e + origin_utm[0]), 3)
            props["utm_n"] = round(float(n + origin_utm[1]), 3)
            props["utm_epsg"] = utm_epsg(zone, north=north)
            props["height_m"] = round(float(h), 3)
            props["height_datum"] = HEIGHT_DATUM
            features.append(
                {
                    "type": "Feature",
                    "geometry": {
                        "type": "Point",
                        "coordinates": [round(float(lon), 8), round(float(lat), 8)],
                    },
                    "properties": props,
                }
            )
    return {"type": "FeatureCollection", "features": features}
