"""``comets bench dacle``: the fire-sensor grid and the alarm tracker against their baselines.

Rows (all measured in the same run as their baseline):

* ``grid update 310x400 ms``: one fire-sensor reading on the paper's 310 × 400 m grid, computed
  on the field of view's bounding window, vs the same update as a masked pass over the whole grid.
* ``associate+fuse 1000x1000 ms``: eq. 8 gating (kd-tree pruned), nearest per UAV and eqs. 9-10
  for 1,000 measures against 1,000 alarms, vs a dense all-pairs Mahalanobis numpy version.
* ``associate+fuse 100x100 vs stonesoup``: the same at 100 × 100 vs Stone Soup 1.9.1
  (DistanceHypothesiser(SquaredMahalanobis, missed_distance=9) + GNNWith2DAssignment +
  InformationKalmanUpdater over a static InformationKalmanPredictor), fed the same measures.
"""

from __future__ import annotations

import math

import numpy as np

from benchmarks.harness import Row, time_per_call
from comets_core.messages import FireSensorReading
from dacle.associator import associate_nearest
from dacle.fusion import fuse
from dacle.grid import FireGrid
from dacle.hypothesiser import gate, gate_dense


def association_problem(
    n_alarms: int, n_measures: int, seed: int = 0, n_uavs: int = 3
) -> dict[str, np.ndarray]:
    """Alarms spread over the 310 × 400 m area and measures drawn around random alarms."""
    rng = np.random.default_rng(seed)

    def spd(n: int, s: float) -> np.ndarray:
        A = rng.normal(size=(n, 3, 3)) * 0.3
        return s**2 * (np.eye(3) + A @ np.swapaxes(A, 1, 2))

    xa = np.c_[
        rng.uniform(0, 310, n_alarms), rng.uniform(0, 400, n_alarms), rng.uniform(0, 5, n_alarms)
    ]
    Ca = spd(n_alarms, 3.0)
    Cm = spd(n_measures, 1.5)
    tgt = rng.integers(0, n_alarms, n_measures)
    L = np.linalg.cholesky(Ca[tgt] + Cm)
    xm = xa[tgt] + np.einsum("nij,nj->ni", L, rng.normal(size=(n_measures, 3)))
    return {"xa": xa, "Ca": Ca, "xm": xm, "Cm": Cm, "uav": rng.integers(0, n_uavs, n_measures)}


def associate_fuse(prob: dict[str, np.ndarray], dense: bool = False):
    """DACLE's association + fusion step on arrays (what the tracker runs per scan)."""
    g = gate_dense if dense else gate
    ai, mj, d2 = g(prob["xa"], prob["Ca"], prob["xm"], prob["Cm"])
    asc = associate_nearest(ai, mj, d2, prob["uav"], len(prob["xm"]))
    return fuse(prob["xa"], prob["Ca"], asc.alarm, prob["xm"], prob["Cm"]), asc


def stonesoup_pipeline(prob: dict[str, np.ndarray]):
    """Build Stone Soup tracks/detections for ``prob`` and a callable running one scan.

    Returns ``(run, tracks, detections)``; ``run()`` returns ``{track index: (x, C) | None}``.
    """
    import datetime

    from stonesoup.dataassociator.neighbour import GNNWith2DAssignment
    from stonesoup.hypothesiser.distance import DistanceHypothesiser
    from stonesoup.measures import SquaredMahalanobis
    from stonesoup.models.measurement.linear import LinearGaussian
    from stonesoup.models.transition.linear import (
        CombinedLinearGaussianTransitionModel,
        RandomWalk,
    )
    from stonesoup.predictor.information import InformationKalmanPredictor
    from stonesoup.types.detection import Detection
    from stonesoup.types.state import InformationState
    from stonesoup.types.track import Track
    from stonesoup.updater.information import InformationKalmanUpdater

    t0 = datetime.datetime(2005, 5, 1, 12, 0, 0)
    t1 = t0 + datetime.timedelta(seconds=1)
    static = CombinedLinearGaussianTransitionModel([RandomWalk(0.0)] * 3)
    predictor = InformationKalmanPredictor(static)
    updater = InformationKalmanUpdater()
    hyp = DistanceHypothesiser(predictor, updater, SquaredMahalanobis(), missed_distance=9.0)
    assoc = GNNWith2DAssignment(hyp)
    tracks = []
    for x, C in zip(prob["xa"], prob["Ca"], strict=True):
        Y = np.linalg.inv(C)
        tracks.append(Track([InformationState((Y @ x).reshape(3, 1), Y, timestamp=t0)]))
    detections = set()
    det_index = {}
    for j, (x, C) in enumerate(zip(prob["xm"], prob["Cm"], strict=True)):
        model = LinearGaussian(ndim_state=3, mapping=(0, 1, 2), noise_covar=C)
        d = Detection(x.reshape(3, 1), timestamp=t1, measurement_model=model)
        detections.add(d)
        det_index[id(d)] = j
    index = {id(tr): i for i, tr in enumerate(tracks)}

    def run():
        hyps = assoc.associate(tracks, detections, t1)
        out = {}
        for tr, h in hyps.items():
            if not h:
                out[index[id(tr)]] = None
                continue
            post = updater.update(h)
            Y = np.asarray(post.precision, dtype=float)
            C = np.linalg.inv(Y)
            out[index[id(tr)]] = (
                C @ np.asarray(post.state_vector, float).ravel(),
                C,
                det_index[id(h.measurement)],
            )
        return out

    return run, tracks, detections


def _reading() -> FireSensorReading:
    return FireSensorReading(
        t=0.0,
        uav="marvin",
        value=1.0,
        detection=True,
        position=np.array([150.0, 200.0, 40.0]),
        yaw=0.3,
        pitch=-math.radians(60.0),
        max_range=80.0,
        h_aperture=math.radians(40.0),
        v_aperture=math.radians(40.0),
        position_cov=np.eye(3),
    )


def run(quick: bool) -> list[Row]:
    min_time = 0.1 if quick else 0.5
    rows: list[Row] = []
    # --- grid
    g = FireGrid()
    r_on = _reading()
    r_off = FireSensorReading(**{**r_on.to_dict(), "detection": False})
    flip = [r_on, r_off]
    k = [0]

    def win() -> None:
        k[0] ^= 1
        g.update(flip[k[0]])

    def whole() -> None:
        k[0] ^= 1
        g.update_masked_whole(flip[k[0]])

    t_win = time_per_call(win, min_time=min_time)
    t_whole = time_per_call(whole, min_time=min_time)
    rows.append(
        Row.compare("grid update 310x400 ms", t_win * 1e3, "ms", "masked whole grid", t_whole * 1e3)
    )
    # --- association + fusion at 1000 x 1000
    big = association_problem(1000, 1000, seed=1)
    t_fast = time_per_call(lambda: associate_fuse(big), min_time=min_time)
    t_dense = time_per_call(lambda: associate_fuse(big, dense=True), min_time=min_time, repeat=3)
    rows.append(
        Row.compare(
            "associate+fuse 1000x1000 ms",
            t_fast * 1e3,
            "ms",
            "dense mahalanobis numpy",
            t_dense * 1e3,
        )
    )
    # --- 100 x 100 against Stone Soup
    small = association_problem(100, 100, seed=2)
    t_small = time_per_call(lambda: associate_fuse(small), min_time=min_time)
    try:
        ss_run, _, _ = stonesoup_pipeline(small)
    except ImportError:  # the optional "bench" extra is not installed
        return rows
    t_ss = time_per_call(ss_run, min_time=0.0, repeat=1 if quick else 3)
    rows.append(
        Row.compare(
            "associate+fuse 100x100 vs stonesoup",
            t_small * 1e3,
            "ms",
            "stonesoup 1.9.1 GNN+InformationKalmanUpdater",
            t_ss * 1e3,
        )
    )
    return rows
