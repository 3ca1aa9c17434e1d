"""GeoJSON export: UTM zone 29 (Lousã) to WGS84, RFC 7946 structure."""

from __future__ import annotations

import json

import numpy as np
import pytest

from deploy.geojson import alarms_feature_collection, enu_to_wgs84, utm_epsg


def test_lousa_origin_is_near_lousa() -> None:
    lonlat = enu_to_wgs84(np.zeros((1, 3)), (564627.0, 4443961.0), 29)
    # Lousã airfield, Portugal: about 40.14 N, 8.24 W.
    assert lonlat[0, 0] == pytest.approx(-8.2413, abs=1e-3)
    assert lonlat[0, 1] == pytest.approx(40.1435, abs=1e-3)


def test_offsets_move_east_and_north() -> None:
    lonlat = enu_to_wgs84(np.array([[0, 0], [100, 0], [0, 100]]), (564627.0, 4443961.0), 29)
    assert lonlat[1, 0] > lonlat[0, 0] and lonlat[1, 1] == pytest.approx(lonlat[0, 1], abs=2e-5)
    assert lonlat[2, 1] > lonlat[0, 1]
    # 100 m north is about 0.0009 degrees of latitude.
    assert lonlat[2, 1] - lonlat[0, 1] == pytest.approx(100 / 111_000, rel=0.01)


def test_feature_collection_is_valid_json() -> None:
    fc = alarms_feature_collection(
        [{"id": 1, "status": "confirmed", "p": 0.97, "position": [10.0, 20.0, 200.0]}],
        (564627.0, 4443961.0),
        29,
    )
    text = json.dumps(fc)
    feature = json.loads(text)["features"][0]
    assert feature["geometry"]["type"] == "Point"
    # RFC 7946: a third coordinate would be ellipsoidal height; the datum height is a property
    assert len(feature["geometry"]["coordinates"]) == 2
    assert feature["properties"]["height_m"] == 200.0
    assert "ellipsoid" in feature["properties"]["height_datum"]
    assert feature["properties"]["utm_e"] == 564637.0
    assert feature["properties"]["utm_epsg"] == 32629
    assert feature["properties"]["status"] == "confirmed"


def test_bad_input_is_named() -> None:
    with pytest.raises(ValueError, match="UTM zone"):
        utm_epsg(0)
    with pytest.raises(ValueError, match="finite"):
        enu_to_wgs84(np.array([[np.nan, 0.0]]), (0.0, 0.0), 29)
