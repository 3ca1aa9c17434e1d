"""Camera files: one camera's intrinsics (and optionally its mounting) as TOML.

``comets calibrate`` writes this format and ``comets aiip --camera`` / ``comets sim --camera``
read it. The schema is :class:`CameraFile` (pydantic, ``extra="forbid"``): ``kind``, ``width``
and ``height`` in pixels, then either ``hfov_deg`` (an ideal pinhole centred on the image) or
``fx``, ``fy``, ``cx``, ``cy`` in pixels, and optionally ``dist = [k1, k2, p1, p2, k3]`` (OpenCV's
model), ``mount`` (3×3 rotation camera → gimbal) and ``mount_offset`` (m, body frame).

Examples
--------
>>> import tempfile, pathlib
>>> import numpy as np
>>> from comets_core.messages import CameraInfo
>>> K = np.array([[610.0, 0.0, 319.5], [0.0, 612.0, 239.5], [0.0, 0.0, 1.0]])
>>> cam = CameraInfo("visual", 640, 480, K, np.array([-0.1, 0.01, 0.0, 0.0, 0.0]))
>>> path = pathlib.Path(tempfile.mkdtemp()) / "camera.toml"
>>> save_camera(path, cam)
>>> print(path.read_text().splitlines()[3])
fx = 610.0
>>> back = load_camera(path)
>>> bool(np.array_equal(back.K, cam.K)), back.width
(True, 640)
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from comets_core.config import Count, PositiveReal, Real, StrictModel, load_document
from comets_core.messages import CameraInfo

__all__ = ["CameraFile", "load_camera", "save_camera"]

Vector3 = tuple[Real, Real, Real]


class CameraFile(StrictModel):
    """The keys of a camera file."""

    kind: Literal["visual", "ir", "photo"] = Field("visual", description="sensor kind")
    width: Count = Field(description="px: image width")
    height: Count = Field(description="px: image height")
    hfov_deg: PositiveReal | None = Field(
        None, description="deg: horizontal field of view of an ideal centred pinhole"
    )
    fx: PositiveReal | None = Field(None, description="px: focal length along x")
    fy: PositiveReal | None = Field(None, description="px: focal length along y")
    cx: Real | None = Field(None, description="px: principal point, x")
    cy: Real | None = Field(None, description="px: principal point, y")
    skew: Real = Field(0.0, description="px: K[0, 1]")
    dist: tuple[Real, Real, Real, Real, Real] = Field(
        (0.0, 0.0, 0.0, 0.0, 0.0), description="OpenCV distortion (k1, k2, p1, p2, k3)"
    )
    mount: tuple[Vector3, Vector3, Vector3] | None = Field(
        None, description="3×3 rotation, camera optical frame → gimbal frame (default: identity)"
    )
    mount_offset: Vector3 = Field(
        (0.0, 0.0, 0.0), description="m: the camera's position in the body frame"
    )

    @model_validator(mode="after")
    def _one_intrinsics(self) -> CameraFile:
        pinhole = [self.fx, self.fy, self.cx, self.cy]
        if self.hfov_deg is not None:
            if any(v is not None for v in pinhole):
                raise ValueError("give either hfov_deg or fx, fy, cx, cy, not both")
            if self.hfov_deg >= 180.0:
                raise ValueError(f"hfov_deg: must be below 180, got {self.hfov_deg}")
        elif any(v is None for v in pinhole):
            missing = [
                k for k, v in zip(("fx", "fy", "cx", "cy"), pinhole, strict=True) if v is None
            ]
            raise ValueError(f"give hfov_deg, or fx, fy, cx, cy (missing: {', '.join(missing)})")
        return self

    def camera_info(self) -> CameraInfo:
        """The :class:`~comets_core.messages.CameraInfo` this file describes."""
        from comets_core.frames import pinhole_K

        if self.hfov_deg is not None:
            K = pinhole_K(self.width, self.height, math.radians(self.hfov_deg))
        else:
            K = np.array([[self.fx, self.skew, self.cx], [0.0, self.fy, self.cy], [0, 0, 1.0]])
        return CameraInfo(
            kind=self.kind,
            width=self.width,
            height=self.height,
            K=np.asarray(K, np.float64),
            dist=np.array(self.dist, np.float64),
            mount=np.eye(3) if self.mount is None else np.array(self.mount, np.float64),
            mount_offset=np.array(self.mount_offset, np.float64),
        )


def load_camera(path: str | Path) -> CameraInfo:
    """Read a camera file; :class:`comets_core.config.ConfigError` names the file and key."""
    return load_document(CameraFile, path).camera_info()


def save_camera(path: str | Path, camera: CameraInfo) -> None:
    """Write ``camera`` as a camera file that :func:`load_camera` reads back exactly."""
    K = np.asarray(camera.K, np.float64)
    lines = [
        f'kind = "{camera.kind}"',
        f"width = {int(camera.width)}",
        f"height = {int(camera.height)}",
        f"fx = {float(K[0, 0])!r}",
        f"fy = {float(K[1, 1])!r}",
        f"cx = {float(K[0, 2])!r}",
        f"cy = {float(K[1, 2])!r}",
    ]
    if K[0, 1] != 0.0:
        lines.append(f"skew = {float(K[0, 1])!r}")
    lines.append(f"dist = {_toml_list(camera.dist)}")
    if not np.array_equal(camera.mount, np.eye(3)):
        rows = ", ".join(_toml_list(r) for r in np.asarray(camera.mount))
        lines.append(f"mount = [{rows}]")
    if np.any(np.asarray(camera.mount_offset) != 0.0):
        lines.append(f"mount_offset = {_toml_list(camera.mount_offset)}")
    Path(path).write_text("\n".join(lines) + "\n")


def _toml_list(values: np.ndarray) -> str:
    """``[1.0, -0.5]``: Python's float repr is valid TOML and round-trips exactly."""
    return "[" + ", ".join(repr(float(v)) for v in np.ravel(values)) + "]"
