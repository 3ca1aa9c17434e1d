"""comets_core.dem: grid convention, bilinear height, file formats and ray casting."""

from __future__ import annotations

import numpy as np
import pytest

from comets_core.dem import DEM, hilly_dem, intersect_rays, load_dem, save_dem


def _plane_dem(a: float = 0.02, b: float = -0.01, c: float = 5.0) -> DEM:
    # a plane is reproduced exactly by bilinear interpolation
    e = -100 + 10.0 * np.arange(21)
    n = -50 + 10.0 * np.arange(16)
    E, N = np.meshgrid(e, n)
    return DEM(a * E + b * N + c, (e[0], n[0]), 10.0, 0.5)


def test_grid_convention_row0_is_south_and_bilinear_exact_on_planes() -> None:
    dem = _plane_dem()
    assert dem.extent == (-100.0, 100.0, -50.0, 100.0)
    assert dem.height(-100.0, -50.0) == pytest.approx(dem.heights[0, 0])
    assert dem.height(-90.0, -50.0) == pytest.approx(dem.heights[0, 1])
    assert dem.height(-100.0, -40.0) == pytest.approx(dem.heights[1, 0])
    rng = np.random.default_rng(0)
    e, n = rng.uniform(-100, 100, 500), rng.uniform(-50, 100, 500)
    np.testing.assert_allclose(dem.height(e, n), 0.02 * e - 0.01 * n + 5.0, atol=1e-12)


def test_bilinear_midpoint_of_a_cell_is_the_mean_of_its_corners() -> None:
    h = np.array([[0.0, 4.0], [8.0, 20.0]])
    dem = DEM(h, (0.0, 0.0), 2.0)
    assert float(dem.height(1.0, 1.0)) == pytest.approx(8.0)
    assert float(dem.height(2.0, 1.0)) == pytest.approx(12.0)


def test_outside_is_nan_and_contains_is_false() -> None:
    dem = _plane_dem()
    inside = dem.contains(np.array([0.0, -100.0, 100.01, 0.0]), np.array([0.0, 100.0, 0.0, -51]))
    assert inside.tolist() == [True, True, False, False]
    h = dem.height(np.array([0.0, 150.0]), np.array([0.0, 0.0]))
    assert np.isfinite(h[0]) and np.isnan(h[1])


def test_npz_and_asc_round_trip_with_utm_origin(tmp_path) -> None:
    dem = hilly_dem(200.0, 10.0, seed=3)
    dem = DEM(dem.heights, dem.origin, dem.resolution, 0.7, (612000.0, 4440000.0), "29N")
    save_dem(dem, tmp_path / "d.npz")
    back = load_dem(tmp_path / "d.npz")
    np.testing.assert_array_equal(back.heights, dem.heights)
    assert back.origin == dem.origin and back.utm_origin == dem.utm_origin
    assert back.utm_zone == "29N" and back.height_std == pytest.approx(0.7)
    save_dem(dem, tmp_path / "d.asc")
    asc = load_dem(tmp_path / "d.asc", utm_origin=dem.utm_origin, utm_zone="29N")
    np.testing.assert_allclose(asc.heights, dem.heights, atol=1e-6)
    np.testing.assert_allclose(asc.origin, dem.origin, atol=1e-9)


def test_asc_first_row_is_north_and_corner_registration(tmp_path) -> None:
    text = (
        "ncols 3\nnrows 2\nxllcorner 1000\nyllcorner 2000\ncellsize 10\nNODATA_value -9999\n"
        "1 2 3\n4 5 -9999\n"
    )
    (tmp_path / "g.asc").write_text(text)
    dem = load_dem(tmp_path / "g.asc")
    # the south-west cell centre is (1005, 2005) in UTM and becomes the local origin
    assert dem.utm_origin == (1005.0, 2005.0) and dem.origin == (0.0, 0.0)
    assert dem.heights[0].tolist()[:2] == [4.0, 5.0] and np.isnan(dem.heights[0, 2])
    assert dem.heights[1].tolist() == [1.0, 2.0, 3.0]


def test_bad_files_and_grids_are_named(tmp_path) -> None:
    with pytest.raises(ValueError, match="heights"):
        DEM(np.zeros(5))
    with pytest.raises(ValueError, match="resolution"):
        DEM(np.zeros((3, 3)), resolution=-1)
    (tmp_path / "bad.asc").write_text("ncols 3\nnrows 3\nxllcorner 0\nyllcorner 0\n1 2 3\n")
    with pytest.raises(ValueError, match="cellsize"):
        load_dem(tmp_path / "bad.asc")
    (tmp_path / "x.tif").write_bytes(b"0")
    with pytest.raises(ValueError, match="format"):
        load_dem(tmp_path / "x.tif")


def test_rays_hit_a_plane_exactly() -> None:
    dem = _plane_dem()
    rng = np.random.default_rng(1)
    n = 300
    targets = np.column_stack([rng.uniform(-90, 90, n), rng.uniform(-40, 90, n), np.zeros(n)])
    targets[:, 2] = dem.height(targets[:, 0], targets[:, 1])
    origins = targets + np.column_stack(
        [rng.uniform(-300, 300, n), rng.uniform(-300, 300, n), rng.uniform(20, 200, n)]
    )
    hits = intersect_rays(dem, origins, targets - origins, 2000.0)
    assert hits.hit.all()
    np.testing.assert_allclose(hits.points, targets, atol=1e-5)


def test_rays_on_hilly_terrain_return_the_first_surface_point() -> None:
    dem = hilly_dem(1000.0, 5.0, amplitude=60.0, seed=2)
    rng = np.random.default_rng(5)
    n = 400
    origins = np.column_stack([rng.uniform(-300, 300, (n, 2)), rng.uniform(120, 200, n)])
    az = rng.uniform(-np.pi, np.pi, n)
    el = rng.uniform(-1.5, -0.2, n)
    d = np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    pts, hit = intersect_rays(dem, origins, d, 3000.0)
    assert hit.mean() > 0.8
    # the point is on the surface
    np.testing.assert_allclose(pts[hit, 2], dem.height(pts[hit, 0], pts[hit, 1]), atol=1e-5)
    # and nothing before it along the ray is below the surface (dense independent check)
    r = np.linalg.norm(pts[hit] - origins[hit], axis=1)
    s = np.linspace(0.0, 1.0, 2000)[None, :] * (r[:, None] - 1e-3)
    samp = origins[hit, None, :] + s[..., None] * d[hit, None, :]
    h = dem.height(samp[..., 0], samp[..., 1])
    assert np.all((samp[..., 2] - h >= -1e-6) | np.isnan(h))


def test_misses_are_flagged_with_nan() -> None:
    dem = hilly_dem(400.0, 5.0, seed=1)
    origins = np.array(
        [
            [0.0, 0.0, 500.0],  # looks up
            [0.0, 0.0, 500.0],  # leaves the map before reaching the ground
            [0.0, 0.0, -50.0],  # starts under the terrain
            [0.0, 0.0, 1000.0],  # beyond max_range
            [0.0, 0.0, 500.0],  # straight down: hits
        ]
    )
    d = np.array([[0, 0, 1.0], [1, 0, -0.01], [0, 0, -1.0], [0, 0, -1.0], [0, 0, -1.0]])
    pts, hit = intersect_rays(dem, origins, d, 600.0)
    assert hit.tolist() == [False, False, False, False, True]
    assert np.isnan(pts[:4]).all() and np.isfinite(pts[4]).all()
    assert pts[4, 2] == pytest.approx(float(dem.height(0.0, 0.0)), abs=1e-6)


def test_height_offset_shifts_the_terrain_per_ray() -> None:
    dem = _plane_dem(0.0, 0.0, 10.0)
    origins = np.array([[0.0, 0.0, 100.0]] * 3)
    d = np.array([[0.0, 0.0, -1.0]] * 3)
    pts, hit = intersect_rays(dem, origins, d, 500.0, height_offset=np.array([0.0, 2.0, -3.0]))
    assert hit.all()
    np.testing.assert_allclose(pts[:, 2], [10.0, 12.0, 7.0], atol=1e-6)


def test_bad_rays_are_named() -> None:
    dem = _plane_dem()
    with pytest.raises(ValueError, match="directions"):
        intersect_rays(dem, np.zeros((2, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="zero-length"):
        intersect_rays(dem, np.zeros((1, 3)), np.zeros((1, 3)))
