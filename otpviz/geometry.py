"""Camera model and frames.

**Camera frame** (librealsense convention): meters, origin at the depth imager, x right, y down,
z forward. **Robot frame**: meters, z up, y horizontal from the robot towards the human, x = y × z
(the paper's evaluation frame). A :class:`CameraMount` is the camera's pose in the robot frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

DISTORTION_MODELS = ("none", "brown_conrady", "inverse_brown_conrady", "modified_brown_conrady", "kannala_brandt4")


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of one stream, in pixels; ``coeffs`` as librealsense orders them."""

    width: int
    height: int
    fx: float
    fy: float
    ppx: float
    ppy: float
    model: str = "none"
    coeffs: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.model not in DISTORTION_MODELS:
            raise ValueError(f"unknown distortion model {self.model!r}")
        if not (0 < self.width <= 8192 and 0 < self.height <= 8192 and self.fx > 0 and self.fy > 0):
            raise ValueError(f"absurd intrinsics {self}")

    @property
    def distorted(self) -> bool:
        return self.model != "none" and any(c != 0.0 for c in self.coeffs)

    def to_rs(self):
        import pyrealsense2 as rs

        i = rs.intrinsics()
        i.width, i.height, i.fx, i.fy, i.ppx, i.ppy = self.width, self.height, self.fx, self.fy, self.ppx, self.ppy
        i.model = getattr(rs.distortion, self.model)
        i.coeffs = list(self.coeffs)
        return i

    @classmethod
    def from_rs(cls, i) -> Intrinsics:
        return cls(
            width=i.width, height=i.height, fx=i.fx, fy=i.fy, ppx=i.ppx, ppy=i.ppy,
            model=str(i.model).split(".")[-1], coeffs=tuple(float(c) for c in i.coeffs),
        )

    @classmethod
    def d435_depth(cls, width: int = 640, height: int = 480) -> Intrinsics:
        """Typical D435 depth intrinsics (about 87° x 58° field of view), no distortion."""
        f = 383.0 * width / 640.0
        return cls(width=width, height=height, fx=f, fy=f, ppx=(width - 1) / 2, ppy=(height - 1) / 2)


@lru_cache(maxsize=8)
def ray_table(intr: Intrinsics) -> np.ndarray:
    """(H, W, 2) float32: for each pixel, (x/z, y/z) of the point it sees. A point at depth z
    (m) is ``(z * rx, z * ry, z)``. Distorted models use librealsense's own deprojection,
    once per intrinsics, so points match ``rs2_deproject_pixel_to_point`` exactly."""
    if not intr.distorted:
        u = (np.arange(intr.width, dtype=np.float64) - intr.ppx) / intr.fx
        v = (np.arange(intr.height, dtype=np.float64) - intr.ppy) / intr.fy
        table = np.empty((intr.height, intr.width, 2), dtype=np.float32)
        table[..., 0] = u[None, :]
        table[..., 1] = v[:, None]
        return table
    import pyrealsense2 as rs

    ri = intr.to_rs()
    deproject = rs.rs2_deproject_pixel_to_point
    table = np.array(
        [[deproject(ri, [u, v], 1.0)[:2] for u in range(intr.width)] for v in range(intr.height)],
        dtype=np.float32,
    )
    table.setflags(write=False)
    return table


@lru_cache(maxsize=8)
def ray_planes(intr: Intrinsics) -> np.ndarray:
    """(2, H, W) float32: :func:`ray_table` as its x/z and y/z planes, each contiguous (window
    arithmetic on a plane is faster than on every other float of the table)."""
    planes = np.ascontiguousarray(np.moveaxis(ray_table(intr), -1, 0))
    planes.setflags(write=False)
    return planes


def points_on_rays(ray_planes: np.ndarray, z: np.ndarray, origin: np.ndarray) -> list[np.ndarray]:
    """The x, y, z planes (each shaped like ``z``, float32) of the points ``origin + z * ray``,
    for depths ``z`` (m) along rays given as planes by :meth:`CameraMount.robot_rays`. Plane by
    plane, 3-5x faster than broadcasting over a last axis of 3."""
    origin = np.asarray(origin, np.float32)
    return [ray_planes[c] * z + origin[c] for c in range(3)]


def within(a: np.ndarray, lohi: tuple[float, float]) -> np.ndarray:
    """Where ``a`` lies in the closed interval ``lohi``."""
    return (a >= lohi[0]) & (a <= lohi[1])


def column_medians(points: np.ndarray) -> np.ndarray:
    """``np.median(points, axis=0)`` of an (N, C) array, N >= 1, with the same values: one
    partition of the transposed copy is 2-4x faster than np.median's per-column work."""
    t = np.ascontiguousarray(points.T)
    half = t.shape[1] // 2
    if t.shape[1] % 2:
        return np.partition(t, half, axis=1)[:, half]
    p = np.partition(t, (half - 1, half), axis=1)
    return (p[:, half - 1] + p[:, half]) / t.dtype.type(2)


def project(intr: Intrinsics, point_m: np.ndarray) -> tuple[float, float] | None:
    """Pixel (u, v) of a camera-frame point, or None behind the camera."""
    x, y, z = (float(c) for c in point_m)
    if z <= 1e-6:
        return None
    if not intr.distorted:
        return intr.ppx + intr.fx * x / z, intr.ppy + intr.fy * y / z
    import pyrealsense2 as rs

    u, v = rs.rs2_project_point_to_pixel(intr.to_rs(), [x, y, z])
    return float(u), float(v)


def deproject_pixel(intr: Intrinsics, u: int, v: int, depth_m: float) -> np.ndarray:
    """Camera-frame point (m) seen at integer pixel (u, v) at depth ``depth_m``."""
    rx, ry = ray_table(intr)[v, u]
    return np.array([rx * depth_m, ry * depth_m, depth_m])


@dataclass(frozen=True)
class CameraMount:
    """The depth camera's pose in the robot frame: ``position_m`` of the imager, looking along
    the robot's +y (towards the human), pitched down by ``tilt_deg`` and turned left by
    ``yaw_deg``. Defaults: a D435 in the chest of a robot, 1.1 m up, tilted 10° down."""

    position_m: tuple[float, float, float] = (0.0, 0.0, 1.10)
    tilt_deg: float = 10.0
    yaw_deg: float = 0.0
    _rotation: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not -90.0 < self.tilt_deg < 90.0 or not -180.0 <= self.yaw_deg <= 180.0:
            raise ValueError(f"absurd camera mount angles: tilt {self.tilt_deg}, yaw {self.yaw_deg}")
        t, w = math.radians(self.tilt_deg), math.radians(self.yaw_deg)
        # columns: camera x (right), y (down), z (forward) in robot coordinates, before yaw
        r = np.array([[1.0, 0.0, 0.0], [0.0, -math.sin(t), math.cos(t)], [0.0, -math.cos(t), -math.sin(t)]])
        yaw = np.array([[math.cos(w), -math.sin(w), 0.0], [math.sin(w), math.cos(w), 0.0], [0.0, 0.0, 1.0]])
        object.__setattr__(self, "_rotation", yaw @ r)

    @property
    def rotation(self) -> np.ndarray:
        """3x3 rotation taking camera-frame vectors to the robot frame."""
        return self._rotation

    def robot_rays(self, rays: np.ndarray) -> np.ndarray:
        """(3, ...) float32 robot-frame offsets from the camera per meter of camera depth, as
        x, y, z planes, for camera rays (..., 2) from :func:`ray_table`: a point at depth z (m)
        lies at ``position_m + z * ray`` (one matmul per camera, not per frame; see
        :func:`points_on_rays`)."""
        cam = np.concatenate([rays, np.ones(rays.shape[:-1] + (1,), np.float32)], axis=-1)
        return np.ascontiguousarray(np.moveaxis((cam @ self._rotation.T).astype(np.float32), -1, 0))

    def to_robot(self, points_cam: np.ndarray) -> np.ndarray:
        """Camera-frame points (..., 3) to the robot frame."""
        return np.asarray(points_cam) @ self._rotation.T + np.asarray(self.position_m)

    def to_camera(self, points_robot: np.ndarray) -> np.ndarray:
        """Robot-frame points (..., 3) to the camera frame."""
        return (np.asarray(points_robot) - np.asarray(self.position_m)) @ self._rotation
