"""The one definition of the project's coordinate frames and camera model (docs/geometry.md).

Every piece of code that turns a pose into a camera, a pixel into a ray or a world point into a
pixel goes through this module: the paper's own lesson (§6) is that incoherent coordinate
systems give wrong and dangerous results.

Frames
------
::

    world (W): local East-North-Up, metres from the mission's UTM origin.

              U (z_W)
              |   N (y_W)
              |  /
              | /
              |/______ E (x_W)

    body (B): attached to the vehicle, x forward, y left, z up (FLU).
        attitude = [roll, pitch, yaw] (IMU), applied in ZYX order:
            R_world_body = Rz(yaw) @ Ry(-pitch) @ Rx(roll)
        yaw   about world up, measured from EAST, counter-clockwise (yaw = pi/2 faces north);
        pitch elevation of the nose: pitch > 0 nose UP;
        roll  about the nose: roll > 0 lowers the RIGHT side (left wing up).

    gimbal (G): the pan/tilt head, FLU with x along the boresight.
            R_body_gimbal = Rz(pan) @ Ry(-tilt)
        pan   about body z (pan > 0 turns the boresight to the LEFT, i.e. counter-clockwise
              seen from above);
        tilt  about the panned y axis, an elevation: tilt < 0 looks DOWN, tilt = -pi/2 nadir.

    camera optical (C): OpenCV's convention, x right, y down, z forward (the optical axis).
            R_gimbal_cam = A @ CameraInfo.mount
        A is the fixed axis swap (optical z -> gimbal x, optical x -> -gimbal y,
        optical y -> -gimbal z); ``CameraInfo.mount`` is the residual boresight misalignment
        (camera optical -> nominal optical, identity for a perfectly aligned camera).

            body                    camera (looking along the boresight)
              z (up)                   z (optical axis, forward)
              |  x (forward)          /
              | /                    /_____ x (right)
        y ____|/                     |
        (left)                       | y (down)

    Composition: R_world_cam = R_world_body @ R_body_gimbal @ R_gimbal_cam; the camera centre is
    C_world = position + R_world_body @ CameraInfo.mount_offset. A world point X has camera
    coordinates X_c = R_world_cam.T @ (X - C_world).

Pinhole + OpenCV distortion (Zhang 2000; paper §3.2): with x = X_c/Z_c, y = Y_c/Z_c,
r² = x² + y², radial = 1 + k1 r² + k2 r⁴ + k3 r⁶,
x' = x·radial + 2 p1 x y + p2 (r² + 2x²), y' = y·radial + p1 (r² + 2y²) + 2 p2 x y,
[u, v, 1] = K [x', y', 1]. ``dist`` is ``(k1, k2, p1, p2, k3)`` as in ``cv2.projectPoints``.

Everything is vectorized: attitudes ``(..., 3)``, pan/tilt ``(...)``, points ``(..., N, 3)``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from comets_core.messages import CameraInfo

# Fixed axis swap from the camera optical frame to the (FLU) gimbal frame: columns are the
# optical axes expressed in gimbal coordinates.
A_GIMBAL_OPTICAL = np.array(
    [
        [0.0, 0.0, 1.0],  # gimbal x (boresight)  = optical z
        [-1.0, 0.0, 0.0],  # gimbal y (left)      = -optical x
        [0.0, -1.0, 0.0],  # gimbal z (up)        = -optical y
    ]
)


def _as_float(value: object, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: not numeric ({exc})") from None
    return arr


def _last_dim(arr: np.ndarray, n: int, name: str) -> None:
    if arr.ndim < 1 or arr.shape[-1] != n:
        raise ValueError(f"{name}: expected shape (..., {n}), got {arr.shape}")


def rot_x(angle: np.ndarray | float) -> np.ndarray:
    """Right-handed rotation about x by ``angle`` (rad), shape ``angle.shape + (3, 3)``."""
    a = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([o, z, z, z, c, -s, z, s, c], axis=-1).reshape(a.shape + (3, 3))


def rot_y(angle: np.ndarray | float) -> np.ndarray:
    """Right-handed rotation about y by ``angle`` (rad)."""
    a = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([c, z, s, z, o, z, -s, z, c], axis=-1).reshape(a.shape + (3, 3))


def rot_z(angle: np.ndarray | float) -> np.ndarray:
    """Right-handed rotation about z by ``angle`` (rad)."""
    a = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([c, -s, z, s, c, z, z, z, o], axis=-1).reshape(a.shape + (3, 3))


def rotation_world_body(attitude: np.ndarray) -> np.ndarray:
    """Body (FLU) → world (ENU) rotation from IMU ``[roll, pitch, yaw]`` (rad), ZYX order.

    ``R = Rz(yaw) @ Ry(-pitch) @ Rx(roll)`` so that pitch > 0 raises the nose (module doc).
    Shape ``(..., 3)`` → ``(..., 3, 3)``.
    """
    att = _as_float(attitude, "attitude")
    _last_dim(att, 3, "attitude")
    return rot_z(att[..., 2]) @ rot_y(-att[..., 1]) @ rot_x(att[..., 0])


def attitude_from_rotation(R_world_body: np.ndarray) -> np.ndarray:
    """Inverse of :func:`rotation_world_body`: ``[roll, pitch, yaw]`` with pitch in [-π/2, π/2]."""
    R = _as_float(R_world_body, "R_world_body")
    pitch = np.arcsin(np.clip(R[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    return np.stack([roll, pitch, yaw], axis=-1)


def rotation_body_gimbal(pan: np.ndarray | float, tilt: np.ndarray | float) -> np.ndarray:
    """Gimbal → body rotation: ``Rz(pan) @ Ry(-tilt)`` (tilt < 0 looks down, module doc)."""
    pan_a = _as_float(pan, "pan")
    tilt_a = _as_float(tilt, "tilt")
    pan_a, tilt_a = np.broadcast_arrays(pan_a, tilt_a)
    return rot_z(pan_a) @ rot_y(-tilt_a)


def rotation_gimbal_camera(mount: np.ndarray | None = None) -> np.ndarray:
    """Camera optical → gimbal rotation: the fixed axis swap times the residual ``mount``."""
    if mount is None:
        return A_GIMBAL_OPTICAL.copy()
    m = _as_float(mount, "mount")
    if m.shape[-2:] != (3, 3):
        raise ValueError(f"mount: expected a 3×3 rotation, got {m.shape}")
    return A_GIMBAL_OPTICAL @ m


def camera_pose(
    position: np.ndarray,
    attitude: np.ndarray,
    pan: np.ndarray | float,
    tilt: np.ndarray | float,
    camera_info: CameraInfo | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """World pose of the camera optical frame: ``(R_world_cam, C_world)``.

    Parameters
    ----------
    position
        (..., 3) vehicle position, ENU m.
    attitude
        (..., 3) ``[roll, pitch, yaw]`` rad.
    pan, tilt
        (...) gimbal encoder angles, rad.
    camera_info
        supplies ``mount`` and ``mount_offset`` (identity / zero if ``None``).

    Returns
    -------
    R_world_cam
        (..., 3, 3) camera optical → world rotation.
    C_world
        (..., 3) camera centre in world.
    """
    pos = _as_float(position, "position")
    _last_dim(pos, 3, "position")
    R_wb = rotation_world_body(attitude)
    R_bg = rotation_body_gimbal(pan, tilt)
    mount = None if camera_info is None else camera_info.mount
    R_wc = R_wb @ R_bg @ rotation_gimbal_camera(mount)
    if camera_info is None:
        C = np.broadcast_to(pos, R_wc.shape[:-2] + (3,)).copy()
    else:
        offset = _as_float(camera_info.mount_offset, "mount_offset")
        C = pos + np.einsum("...ij,j->...i", R_wb, offset)
    return R_wc, C


def pinhole_K(width: int, height: int, hfov: float) -> np.ndarray:
    """Square-pixel intrinsics with the principal point at the image centre and horizontal
    field of view ``hfov`` (rad). Pixel centres at integers (OpenCV): ``cx = (width - 1) / 2``."""
    if not (0.0 < hfov < np.pi):
        raise ValueError(f"hfov: expected (0, pi) rad, got {hfov}")
    f = (width / 2.0) / np.tan(hfov / 2.0)
    return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def _dist5(dist: np.ndarray | None) -> np.ndarray:
    if dist is None:
        return np.zeros(5)
    d = _as_float(dist, "dist").ravel()
    if d.size not in (4, 5):
        raise ValueError(f"dist: expected (k1, k2, p1, p2[, k3]), got {d.size} values")
    return np.concatenate([d, np.zeros(5 - d.size)])


def _check_K(K: np.ndarray) -> np.ndarray:
    Km = _as_float(K, "K")
    if Km.shape != (3, 3):
        raise ValueError(f"K: expected 3×3, got {Km.shape}")
    if Km[0, 0] <= 0 or Km[1, 1] <= 0:
        raise ValueError("K: focal lengths must be positive")
    return Km


def distort_normalized(xy: np.ndarray, dist: np.ndarray | None) -> np.ndarray:
    """Apply OpenCV's radial-tangential distortion to normalized coordinates ``(..., 2)``."""
    k1, k2, p1, p2, k3 = _dist5(dist)
    x, y = xy[..., 0], xy[..., 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return np.stack([xd, yd], axis=-1)


def undistort_normalized(
    xy_d: np.ndarray, dist: np.ndarray | None, iterations: int = 10
) -> np.ndarray:
    """Invert :func:`distort_normalized` by Newton's method (vectorized 2×2 solves).

    Newton converges quadratically for the distortion of real lenses inside the image, where
    OpenCV's fixed-point iteration is only linear; the result matches ``cv2.undistortPoints``.
    """
    k1, k2, p1, p2, k3 = _dist5(dist)
    xy_d = np.asarray(xy_d, dtype=np.float64)
    if not np.any([k1, k2, p1, p2, k3]) or xy_d.size == 0:
        return xy_d.copy()
    if p1 == 0.0 and p2 == 0.0:
        return _undistort_radial(xy_d, k1, k2, k3, iterations)
    x, y = xy_d[..., 0], xy_d[..., 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    x, y = x / radial, y / radial  # one fixed-point step: a close start for Newton
    for _ in range(iterations):
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d r²
        fx = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - xy_d[..., 0]
        fy = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - xy_d[..., 1]
        jxx = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x
        jxy = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
        jyx = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
        jyy = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x
        det = jxx * jyy - jxy * jyx
        det = np.where(np.abs(det) < 1e-12, 1e-12, det)
        dx = (jyy * fx - jxy * fy) / det
        dy = (-jyx * fx + jxx * fy) / det
        x -= dx
        y -= dy
        if np.max(np.abs(dx) + np.abs(dy)) < 1e-12:
            break
    return np.stack([x, y], axis=-1)


def _undistort_radial(
    xy_d: np.ndarray, k1: float, k2: float, k3: float, iterations: int
) -> np.ndarray:
    """Radial-only distortion is a 1-D problem in the radius: Newton on
    ``r (1 + k1 r² + k2 r⁴ + k3 r⁶) = r_d``, then the point is scaled by ``r / r_d`` (a
    quarter of the work of the 2-D Newton, which matters inside the UT's inner loop)."""
    rd = np.hypot(xy_d[..., 0], xy_d[..., 1])
    r2 = rd * rd
    r = rd / (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3)))
    for _ in range(iterations):
        r2 = r * r
        g = r * (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))) - rd
        dg = 1.0 + r2 * (3.0 * k1 + r2 * (5.0 * k2 + 7.0 * k3 * r2))
        step = g / dg
        r = r - step
        if np.max(np.abs(step)) < 1e-13:
            break
    scale = np.where(rd > 0, r / np.where(rd > 0, rd, 1.0), 1.0)
    return xy_d * scale[..., None]


def project(
    points_world: np.ndarray,
    R_world_cam: np.ndarray,
    C_world: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Project world points to pixels (pinhole + OpenCV distortion, module doc).

    Parameters
    ----------
    points_world
        (..., N, 3) ENU m.
    R_world_cam
        (..., 3, 3) camera optical → world; leading dims broadcast with the points'.
    C_world
        (..., 3) camera centre.
    K
        3×3 intrinsics; dist : ``(k1, k2, p1, p2, k3)`` or ``None``.

    Returns
    -------
    uv
        (..., N, 2) pixels; NaN for points not in front of the camera.
    in_front
        (..., N) bool, ``Z_c > 0``.
    """
    P = _as_float(points_world, "points_world")
    _last_dim(P, 3, "points_world")
    R = _as_float(R_world_cam, "R_world_cam")
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"R_world_cam: expected (..., 3, 3), got {R.shape}")
    C = _as_float(C_world, "C_world")
    _last_dim(C, 3, "C_world")
    Km = _check_K(K)
    # Row-vector form of X_c = R^T (X - C): (X - C) @ R.
    Xc = (P - C[..., None, :]) @ R
    Z = Xc[..., 2]
    in_front = Z > 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = Xc[..., :2] / np.where(in_front, Z, np.nan)[..., None]
    xd = distort_normalized(xy, dist)
    u = Km[0, 0] * xd[..., 0] + Km[0, 1] * xd[..., 1] + Km[0, 2]
    v = Km[1, 1] * xd[..., 1] + Km[1, 2]
    return np.stack([u, v], axis=-1), in_front


def pixel_rays(
    uv: np.ndarray,
    R_world_cam: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray | None = None,
) -> np.ndarray:
    """Unit world directions of the rays through pixels ``uv`` (..., 2) (undistorted first).

    ``R_world_cam`` (..., 3, 3) broadcasts with ``uv``'s leading dimensions, e.g. ``uv`` (S, 2)
    with one rotation per sigma point ``(S, 3, 3)``.
    """
    pix = _as_float(uv, "uv")
    _last_dim(pix, 2, "uv")
    R = _as_float(R_world_cam, "R_world_cam")
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"R_world_cam: expected (..., 3, 3), got {R.shape}")
    Km = _check_K(K)
    yd = (pix[..., 1] - Km[1, 2]) / Km[1, 1]
    xd = (pix[..., 0] - Km[0, 2] - Km[0, 1] * yd) / Km[0, 0]
    xy = undistort_normalized(np.stack([xd, yd], axis=-1), dist)
    d_cam = np.concatenate([xy, np.ones(xy.shape[:-1] + (1,))], axis=-1)
    d_cam /= np.linalg.norm(d_cam, axis=-1, keepdims=True)
    return np.einsum("...ij,...j->...i", R, d_cam)


def pan_tilt_towards(
    position: np.ndarray,
    attitude: np.ndarray,
    target: np.ndarray,
    camera_info: CameraInfo | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Gimbal ``(pan, tilt)`` that put ``target`` (ENU) on the boresight (mount assumed ideal).

    The target direction is expressed in the body frame; ``pan = atan2(y, x)`` and
    ``tilt = atan2(z, hypot(x, y))``, the inverse of :func:`rotation_body_gimbal`.
    """
    pos = _as_float(position, "position")
    tgt = _as_float(target, "target")
    _last_dim(pos, 3, "position")
    _last_dim(tgt, 3, "target")
    R_wb = rotation_world_body(attitude)
    if camera_info is not None:
        pos = pos + np.einsum("...ij,j->...i", R_wb, _as_float(camera_info.mount_offset, "o"))
    d_body = np.einsum("...ji,...j->...i", R_wb, tgt - pos)
    pan = np.arctan2(d_body[..., 1], d_body[..., 0])
    tilt = np.arctan2(d_body[..., 2], np.hypot(d_body[..., 0], d_body[..., 1]))
    return pan, tilt


def rvec_tvec(R_world_cam: np.ndarray, C_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV ``(rvec, tvec)`` of a single camera pose (world → camera), for cv2 functions."""
    import cv2

    R_cw = np.asarray(R_world_cam, dtype=np.float64).T
    rvec, _ = cv2.Rodrigues(R_cw)
    tvec = -R_cw @ np.asarray(C_world, dtype=np.float64)
    return rvec.ravel(), tvec
