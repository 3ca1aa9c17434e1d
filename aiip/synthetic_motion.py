"""Synthetic image sequences with known homographies (for tests and benchmarks of §3.3).

A large textured "ground" image is viewed by a jittering, slowly drifting camera; each frame is
a perspective warp of it, so the true frame-to-reference homography is known exactly.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np


class Sequence(NamedTuple):
    frames: list[np.ndarray]  # uint8 grey (or RGB) frames
    H_ref: list[np.ndarray]  # true frame t → frame 0 pixel homographies
    ground: np.ndarray


def textured_ground(
    width: int, height: int, seed: int | np.random.Generator = 0, rgb: bool = False
) -> np.ndarray:
    """A corner-rich, non-repetitive texture: multi-scale noise plus random blobs and boxes."""
    rng = np.random.default_rng(seed)
    img = np.zeros((height, width), np.float32)
    for scale, amp in ((64, 90.0), (16, 50.0), (4, 30.0)):
        small = rng.normal(0, 1, (height // scale + 2, width // scale + 2)).astype(np.float32)
        img += amp * cv2.resize(small, (width, height), interpolation=cv2.INTER_CUBIC)
    canvas = np.zeros((height, width), np.float32)
    n = max(20, width * height // 4000)
    for _ in range(n):  # loop over shapes, not pixels
        x, y = int(rng.integers(0, width)), int(rng.integers(0, height))
        s = int(rng.integers(3, 25))
        val = float(rng.uniform(-120, 120))
        if rng.random() < 0.5:
            cv2.rectangle(canvas, (x, y), (x + s, y + int(rng.integers(3, 25))), val, -1)
        else:
            cv2.circle(canvas, (x, y), s // 2 + 2, val, -1)
    img = cv2.GaussianBlur(img + canvas, (0, 0), 1.0) + 128.0
    grey = np.clip(img, 0, 255).astype(np.uint8)
    if not rgb:
        return grey
    tint = np.stack([grey, np.clip(grey * 0.9 + 20, 0, 255), np.clip(grey * 0.8, 0, 255)], -1)
    return tint.astype(np.uint8)


def camera_sequence(
    n_frames: int,
    width: int = 384,
    height: int = 287,
    *,
    seed: int = 0,
    jitter_px: float = 6.0,
    jitter_rad: float = 0.01,
    drift_px: float = 0.5,
    velocity: tuple[float, float] = (0.0, 0.0),
    perspective: float = 2e-5,
    noise: float = 2.0,
    rgb: bool = False,
) -> Sequence:
    """Frames of a hovering camera: jitter (shaking) around a slowly drifting position.

    ``drift_px`` per frame of translation random walk, ``velocity`` a steady pan (px/frame);
    ``jitter_px``/``jitter_rad`` the frame-to-frame shake; ``perspective`` the magnitude of
    the projective terms; ``noise`` the std of additive sensor noise (grey levels).
    """
    rng = np.random.default_rng(seed)
    speed = float(np.hypot(*velocity))
    margin = int(4 * jitter_px + (drift_px + speed) * n_frames + 0.3 * max(width, height)) + 20
    gw, gh = width + 2 * margin, height + 2 * margin
    ground = textured_ground(gw, gh, rng, rgb)
    frames, Hs = [], []
    drift = np.zeros(2)
    M0 = None
    c = np.array([width / 2.0, height / 2.0])
    for _ in range(n_frames):
        drift += rng.normal(0, drift_px, 2) + np.asarray(velocity)
        t = drift + rng.normal(0, jitter_px, 2)
        th = rng.normal(0, jitter_rad)
        s = 1.0 + rng.normal(0, 0.003)
        R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]) * s
        A = np.eye(3)
        A[:2, :2] = R
        A[:2, 2] = c - R @ c + t
        A[2, :2] = rng.normal(0, perspective, 2)
        # frame pixel -> ground pixel: shift by the margin after the camera motion
        G = np.array([[1.0, 0, margin], [0, 1.0, margin], [0, 0, 1.0]]) @ A
        M = np.linalg.inv(G)  # ground -> frame
        frame = cv2.warpPerspective(ground, M, (width, height), flags=cv2.INTER_LINEAR)
        if noise > 0:
            frame = np.clip(frame + rng.normal(0, noise, frame.shape), 0, 255).astype(np.uint8)
        if M0 is None:
            M0 = M
        H = M0 @ G
        frames.append(frame)
        Hs.append(H / H[2, 2])
    return Sequence(frames, Hs, ground)
