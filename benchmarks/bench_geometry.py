"""``comets bench geometry``: stabilization, UT geolocation, ray casting, homography, matching.

Every row is measured side by side with its peer in the same run (PEERS.md). vidstab does not
import with OpenCV 5, so the stabilization peer is OpenCV's own GFTT + LK +
``findHomography(LMEDS)`` + ``warpPerspective`` pipeline; the two stabilizers are stepped in
lockstep, frame by frame, so that load from other processes hits both alike. The UT peer is
filterpy's ``MerweScaledSigmaPoints`` with a Python loop of eq. 1 over the sigma points.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from aiip.geolocation import geolocate_blob, geolocate_blobs, project_states
from aiip.homography import apply_h, corner_error, find_homography
from aiip.matching import MatchParams, track_windows
from aiip.stabilize import Stabilizer, interframe_psnr, warp_to_reference
from aiip.synthetic_motion import camera_sequence
from benchmarks.harness import Row, time_per_call
from comets_core import frames
from comets_core.dem import hilly_dem, intersect_rays
from comets_core.messages import CameraInfo, Pose

PEER = "GFTT+LK+LMEDS+warp (vidstab n/a on OpenCV 5)"


class _PeerStabilizer:
    """The plain OpenCV pipeline: corners re-detected in every frame, frame-to-frame H chained."""

    def __init__(self) -> None:
        self.prev: np.ndarray | None = None
        self.H = np.eye(3)

    def step(self, gray: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.prev is not None:
            p0 = cv2.goodFeaturesToTrack(self.prev, 200, 0.01, 10)
            if p0 is not None:
                p1, st, _ = cv2.calcOpticalFlowPyrLK(self.prev, gray, p0, None)
                ok = st.ravel() == 1
                if ok.sum() >= 4:
                    H, _ = cv2.findHomography(p1[ok], p0[ok], cv2.LMEDS)
                    if H is not None:
                        self.H = self.H @ H
        self.prev = gray
        h, w = gray.shape
        return cv2.warpPerspective(gray, self.H, (w, h)), self.H.copy()


def _stabilize_rows(width: int, height: int, n_frames: int) -> list[Row]:
    seq = camera_sequence(n_frames, width, height, seed=7, jitter_px=5.0, drift_px=0.5)
    mine, peer = Stabilizer(), _PeerStabilizer()
    t_mine = t_peer = 0.0
    out_m, H_m, out_p, H_p = [], [], [], []
    for f in seq.frames:  # lockstep, alternating who goes first
        order = (0, 1) if len(out_m) % 2 else (1, 0)
        for who in order:
            t0 = time.perf_counter()
            if who == 0:
                info = mine.update(f)
                out_m.append(warp_to_reference(f, info.H))
                H_m.append(info.H)
                t_mine += time.perf_counter() - t0
            else:
                o, H = peer.step(f)
                out_p.append(o)
                H_p.append(H)
                t_peer += time.perf_counter() - t0
    n = len(seq.frames)
    size = f"{width}x{height}"
    err_m = np.median(
        [corner_error(H, T, width, height) for H, T in zip(H_m, seq.H_ref, strict=True)]
    )
    err_p = np.median(
        [corner_error(H, T, width, height) for H, T in zip(H_p, seq.H_ref, strict=True)]
    )
    return [
        Row.compare(
            f"stabilize {size} ms vs opencv peer", 1e3 * t_mine / n, "ms", PEER, 1e3 * t_peer / n
        ),
        Row.compare(
            f"stabilize {size} interframe PSNR vs opencv peer",
            interframe_psnr(out_m, H_m),
            "dB",
            PEER,
            interframe_psnr(out_p, H_p),
        ),
        Row.compare(f"stabilize {size} median registration error", err_m, "px", PEER, err_p),
    ]


def _geolocation_setup():
    dem = hilly_dem(3000.0, 5.0, amplitude=40.0, seed=1, height_std=1.0)
    cam = CameraInfo(
        "ir", 640, 480, frames.pinhole_K(640, 480, np.radians(50)), np.array([-0.1, 0.01, 0, 0, 0])
    )
    cs = np.diag([1.0, 1.0, 2.0, *np.radians([1.0, 1.0, 2.0, 0.5, 0.5]) ** 2])
    pose = Pose(
        0.0, "heliv", np.array([0.0, 0.0, 150.0]), np.array([0.02, -0.03, 0.5]), 0.1, -0.8, cs
    )
    return dem, cam, pose


def _ut_rows() -> list[Row]:
    from filterpy.kalman import MerweScaledSigmaPoints
    from filterpy.kalman import unscented_transform as fp_ut

    dem, cam, pose = _geolocation_setup()
    pixel, C_o = np.array([330.0, 250.0]), np.eye(2) * 4.0
    x0 = np.concatenate([pose.position, pose.attitude, [pose.pan, pose.tilt], pixel, [0.0]])
    P = np.zeros((11, 11))
    P[:8, :8], P[8:10, 8:10], P[10, 10] = pose.cov, C_o, 1.0
    points = MerweScaledSigmaPoints(11, alpha=1.0, beta=2.0, kappa=0.0)

    def looped() -> None:
        sig = points.sigma_points(x0, P)
        ys = np.array([project_states(s[None], cam, dem)[0][0] for s in sig])  # per sigma point
        fp_ut(ys, points.Wm, points.Wc)

    t_mine = time_per_call(lambda: geolocate_blob(pixel, C_o, pose, cam, dem))
    t_loop = time_per_call(looped)
    blobs = np.column_stack([np.linspace(100, 540, 10), np.linspace(150, 400, 10)])
    t_ten = time_per_call(lambda: geolocate_blobs(blobs, C_o, pose, cam, dem)) / len(blobs)
    return [
        Row.compare(
            "UT geolocation per measure, 10 blobs per frame, vs filterpy",
            1e6 * t_ten,
            "us",
            "filterpy MerweScaledSigmaPoints + Python loop",
            1e6 * t_loop,
        ),
        Row.compare(
            "UT geolocation per measure vs filterpy",
            1e6 * t_mine,
            "us",
            "filterpy MerweScaledSigmaPoints + Python loop",
            1e6 * t_loop,
        ),
    ]


def _ray_rows() -> list[Row]:
    dem = hilly_dem(3000.0, 5.0, amplitude=60.0, seed=2)
    rng = np.random.default_rng(0)
    n = 1000
    O = np.column_stack([rng.uniform(-500, 500, (n, 2)), rng.uniform(150, 250, n)])
    az, el = rng.uniform(-np.pi, np.pi, n), rng.uniform(-1.4, -0.3, n)
    D = np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    t_vec = time_per_call(lambda: intersect_rays(dem, O, D, 3000.0), repeat=3)
    sub = 50  # the loop is slow: time 50 rays, scale to 1,000

    def loop() -> None:
        for i in range(sub):
            intersect_rays(dem, O[i : i + 1], D[i : i + 1], 3000.0)

    t_loop = time_per_call(loop, repeat=3) * n / sub
    return [
        Row.compare(
            "ray casting per 1000 rays",
            1e3 * t_vec,
            "ms",
            "same march+refine, Python loop per ray",
            1e3 * t_loop,
        )
    ]


def _homography_rows(n_cases: int) -> list[Row]:
    rng = np.random.default_rng(0)
    errs: dict[str, list[float]] = {m: [] for m in ("lmeds+fair", "lmeds", "ransac", "magsac")}
    times: dict[str, float] = dict.fromkeys(errs, 0.0)
    for k in range(n_cases):
        src4 = np.array([[0, 0], [640, 0], [640, 480], [0, 480]], dtype=np.float32)
        H = cv2.getPerspectiveTransform(
            src4, (src4 + rng.uniform(-60, 60, (4, 2))).astype(np.float32)
        )
        a = rng.uniform([0, 0], [640, 480], (200, 2))
        b = apply_h(H, a) + rng.normal(0, 1.0, (200, 2))
        out = rng.random(200) < 0.4
        b[out] = rng.uniform([0, 0], [640, 480], (int(out.sum()), 2))
        for m in errs:
            t0 = time.perf_counter()
            res = find_homography(a, b, m, seed=k)
            times[m] += time.perf_counter() - t0
            errs[m].append(corner_error(res.H, H, 640, 480))
    med = {m: float(np.median(v)) for m, v in errs.items()}
    rows = [
        Row.compare(
            f"homography 40% outliers corner px LMedS+Fair vs {name}",
            med["lmeds+fair"],
            "px",
            name,
            med[m],
        )
        for m, name in (
            ("lmeds", "cv2 LMEDS"),
            ("ransac", "cv2 RANSAC 3px"),
            ("magsac", "cv2 USAC_MAGSAC"),
        )
    ]
    rows.append(
        Row.compare(
            "homography 200 matches ms LMedS+Fair vs cv2 LMEDS",
            1e3 * times["lmeds+fair"] / n_cases,
            "ms",
            "cv2 LMEDS",
            1e3 * times["lmeds"] / n_cases,
        )
    )
    return rows


def _matching_rows(n_cases: int) -> list[Row]:
    """Cluster-constrained tracking + LMedS/Fair against plain LK + RANSAC on pairs where a
    third of the image deforms (smoke, flames: content reshuffled between frames)."""
    params = MatchParams(max_corners=300, min_distance=6.0)
    e_mine, e_peer, s_mine, s_peer = [], [], [], []
    for k in range(n_cases):
        seq = camera_sequence(2, seed=100 + k, jitter_px=4.0, noise=1.0)
        a, b = seq.frames[0], seq.frames[1].copy()
        rng = np.random.default_rng(k)
        y0, x0 = int(rng.integers(0, 120)), int(rng.integers(0, 200))
        region = b[y0 : y0 + 160, x0 : x0 + 180]
        blocks = region.reshape(16, 10, 18, 10).swapaxes(1, 2).reshape(-1, 10, 10)
        region[:] = (
            blocks[rng.permutation(len(blocks))]
            .reshape(16, 18, 10, 10)
            .swapaxes(1, 2)
            .reshape(160, 180)
        )
        H_true = np.linalg.inv(seq.H_ref[1])  # frame 0 -> frame 1
        src = cv2.goodFeaturesToTrack(a, 300, 0.01, 6.0).reshape(-1, 2).astype(np.float64)
        dst, ok = track_windows(a, b, src, None, params)
        res = find_homography(src[ok], dst[ok])
        e_mine.append(corner_error(res.H, H_true, 384, 287))
        good = np.linalg.norm(apply_h(H_true, src) - dst, axis=1) < 2.0
        s_mine.append(float(good[ok].mean()))
        p1, st, _ = cv2.calcOpticalFlowPyrLK(a, b, src.astype(np.float32).reshape(-1, 1, 2), None)
        st = st.ravel() == 1
        p1 = p1.reshape(-1, 2).astype(np.float64)
        Hp, _ = cv2.findHomography(src[st], p1[st], cv2.RANSAC, 3.0)
        e_peer.append(corner_error(Hp, H_true, 384, 287))
        s_peer.append(float((np.linalg.norm(apply_h(H_true, src) - p1, axis=1) < 2.0)[st].mean()))
    return [
        Row.compare(
            "matching corner px clusters+LMedS+Fair vs LK+RANSAC",
            float(np.median(e_mine)),
            "px",
            "pyramidal LK + RANSAC",
            float(np.median(e_peer)),
        ),
        Row.compare(
            "matching inlier share of kept matches vs plain LK",
            float(np.mean(s_mine)),
            "share",
            "pyramidal LK (all tracked)",
            float(np.mean(s_peer)),
        ),
    ]


def run(quick: bool) -> list[Row]:
    n = 60 if quick else 200
    rows = _stabilize_rows(384, 287, n)
    rows += _stabilize_rows(640, 480, n)
    rows += _ut_rows()
    rows += _ray_rows()
    rows += _homography_rows(20 if quick else 100)
    rows += _matching_rows(5 if quick else 20)
    return rows
