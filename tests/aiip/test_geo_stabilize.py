"""aiip.stabilize: registration accuracy, PSNR gain, keyframe re-anchoring against drift."""

from __future__ import annotations

import numpy as np
import pytest

from aiip.homography import corner_error
from aiip.stabilize import (
    StabilizeParams,
    Stabilizer,
    interframe_psnr,
    overlap_fraction,
    psnr,
    stabilize,
)
from aiip.synthetic_motion import camera_sequence


def _run(seq, params=None):
    st = Stabilizer(params)
    infos = [st.update(f) for f in seq.frames]
    errs = [corner_error(i.H, H, 384, 287) for i, H in zip(infos, seq.H_ref, strict=True)]
    return st, infos, np.array(errs)


def test_stabilized_sequence_is_registered_and_psnr_rises() -> None:
    seq = camera_sequence(40, seed=1)
    out = list(stabilize(seq.frames))
    frames = [f for f, _ in out]
    Hs = [i.H for _, i in out]
    errs = [corner_error(H, Ht, 384, 287) for H, Ht in zip(Hs, seq.H_ref, strict=True)]
    assert np.median(errs) < 0.3 and max(errs) < 1.0
    before, after = interframe_psnr(seq.frames), interframe_psnr(frames, Hs)
    assert after > before + 15.0


def test_keyframes_drift_less_than_chained_frame_to_frame_homographies() -> None:
    # a drifting camera: the keyframe must be re-anchored several times
    seq = camera_sequence(150, seed=2, drift_px=1.0, velocity=(1.5, 0.8), jitter_px=4.0)
    st_key, _, err_key = _run(seq, StabilizeParams(anchor="keyframe"))
    _, _, err_prev = _run(seq, StabilizeParams(anchor="previous"))
    _, _, err_hyb = _run(seq, StabilizeParams(anchor="hybrid"))
    assert st_key.reanchors >= 2
    assert err_key[-1] < err_prev[-1]
    assert np.mean(err_key[-30:]) < 0.7 * np.mean(err_prev[-30:])
    # the hybrid chain is corrected by its keyframes: less drift than the pure chain
    assert np.mean(err_hyb[-30:]) < np.mean(err_prev[-30:])


def test_rgb_frames_and_failures_are_handled() -> None:
    seq = camera_sequence(5, seed=3, rgb=True)
    st = Stabilizer()
    for f in seq.frames:
        info = st.update(f)
        assert info.ok
    # a blank frame cannot be registered: the stabilizer keeps the last transform and restarts
    info = st.update(np.zeros_like(seq.frames[0]))
    assert not info.ok and np.all(np.isfinite(info.H))
    with pytest.raises(ValueError, match="shape"):
        st.update(np.zeros((10, 10), np.uint8))
    with pytest.raises(ValueError, match="anchor"):
        Stabilizer(StabilizeParams(anchor="nope"))


def test_overlap_and_psnr_helpers() -> None:
    assert overlap_fraction(np.eye(3), 100, 50) == pytest.approx(1.0)
    shift = np.array([[1.0, 0, 50], [0, 1, 0], [0, 0, 1]])
    assert overlap_fraction(shift, 100, 50) == pytest.approx(0.5)
    a = np.full((10, 10), 100, np.uint8)
    b = a.copy()
    b[0, 0] = 110
    assert psnr(a, a) == float("inf")
    assert psnr(a, b) == pytest.approx(10 * np.log10(255**2 / 1.0))
    with pytest.raises(ValueError, match="two frames"):
        interframe_psnr([a])
