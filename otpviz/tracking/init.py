"""Hand initializers behind one small interface, and an asynchronous wrapper for slow ones.

An initializer's :meth:`begin` takes a frame and returns an :class:`InitJob`; the job says when it
is done and then gives the hand position (camera frame, m) or raises :class:`InitError`. Instant
initializers return a finished job; :class:`AsyncInitializer` runs a slow detector (like the
paper's OpenPose step, 0.3-0.4 s) on a worker thread while the tracker buffers frames.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import cv2
import numpy as np

from otpviz.geometry import CameraMount, deproject_pixel, ray_table
from otpviz.tracking.hand import depth_to_meters
from otpviz.types import Frame


class InitError(Exception):
    """No hand could be found in this frame; the message says why."""


class InitJob:
    """A (possibly running) initialization on one frame."""

    def __init__(self, frame: Frame) -> None:
        self.frame = frame
        self._done = threading.Event()
        self._position: np.ndarray | None = None
        self._error: Exception | None = None

    def finish(self, position: np.ndarray | None = None, error: Exception | None = None) -> InitJob:
        self._position, self._error = position, error
        self._done.set()
        return self

    def done(self) -> bool:
        return self._done.is_set()

    def wait(self, timeout_s: float | None = None) -> bool:
        return self._done.wait(timeout_s)

    def result(self) -> np.ndarray:
        """Hand position, camera frame (m); raises InitError if none was found."""
        if not self._done.is_set():
            raise RuntimeError("initialization still running")
        if self._error is not None:
            raise self._error
        return self._position


class Initializer:
    """Base: subclasses implement :meth:`detect`, a blocking search on one frame."""

    name = "base"

    def detect(self, frame: Frame) -> np.ndarray:
        raise NotImplementedError

    def begin(self, frame: Frame) -> InitJob:
        job = InitJob(frame)
        try:
            return job.finish(position=self.detect(frame))
        except InitError as exc:
            return job.finish(error=exc)


@dataclass(frozen=True)
class InteractionVolume:
    """Where a person can be, robot frame (m): x and y ranges, height range."""

    x_m: tuple[float, float] = (-1.5, 1.5)
    y_m: tuple[float, float] = (0.25, 3.5)
    z_m: tuple[float, float] = (0.6, 2.2)  # above the knees


class DepthInitializer(Initializer):
    """The person is the largest connected foreground blob inside the interaction volume
    (depth discontinuities above ``edge_m`` separate blobs: furniture well behind the person does
    not join, while a hand reaching towards the camera, 0.3 m in front of its own forearm, does).

    The hand is an end of an arm: a blob point that sticks out of the torso, sideways by more
    than ``lateral_m`` from the torso's vertical axis (below the chest) or forwards by more than ``forward_m``
    from the torso's front; of those, on the ``hand`` side ("right", "left" or "any"), the one
    nearest the robot (smallest robot-frame y). The result is the mean of the blob points within
    ``tip_radius_m`` of it. With no torso in view it falls back to the point nearest the robot."""

    name = "depth"

    def __init__(
        self,
        mount: CameraMount | None = None,
        volume: InteractionVolume = InteractionVolume(),
        edge_m: float = 0.5,
        min_blob_px: int = 300,
        tip_radius_m: float = 0.06,
        lateral_m: float = 0.2,
        forward_m: float = 0.2,
        chest_band_m: tuple[float, float] = (1.1, 1.45),
        hand: str = "right",
        stride: int = 2,
    ) -> None:
        if hand not in ("right", "left", "any"):
            raise ValueError(f"hand must be right, left or any, got {hand!r}")
        self.mount = mount or CameraMount()
        self.volume = volume
        self.edge_m = edge_m
        self.min_blob_px = min_blob_px
        self.tip_radius_m = tip_radius_m
        self.lateral_m, self.forward_m, self.chest_band_m, self.hand = lateral_m, forward_m, chest_band_m, hand
        #: work on every stride-th pixel: a person is big (coarser strides pick worse tips)
        self.stride = stride

    def person_mask(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """(mask of the person blob, robot-frame points (..., 3)), on every stride-th pixel."""
        k = self.stride
        z = depth_to_meters(frame.depth[::k, ::k], frame.depth_scale)
        rays = ray_table(frame.intrinsics)[::k, ::k]
        cam = np.concatenate([rays * z[..., None], z[..., None]], axis=-1)
        robot = self.mount.to_robot(cam)
        vol = self.volume
        inside = (z > 0) & _within(robot[..., 0], vol.x_m) & _within(robot[..., 1], vol.y_m) & _within(
            robot[..., 2], vol.z_m
        )
        # cut the mask at depth discontinuities so touching-in-the-image surfaces separate
        jump = np.zeros_like(inside)
        jump[:, 1:] |= np.abs(np.diff(z, axis=1)) > self.edge_m
        jump[1:, :] |= np.abs(np.diff(z, axis=0)) > self.edge_m
        n, labels, stats, _ = cv2.connectedComponentsWithStats((inside & ~jump).astype(np.uint8), connectivity=4)
        if n <= 1:
            raise InitError("no person in view: nothing inside the interaction volume")
        best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        if stats[best, cv2.CC_STAT_AREA] * k * k < self.min_blob_px:
            raise InitError(f"no person in view: largest blob has {stats[best, cv2.CC_STAT_AREA]} px")
        return labels == best, robot

    def body_position(self, frame: Frame) -> np.ndarray | None:
        """The person's chest (robot frame, m): blob points in the chest band, median x and z,
        front y + 0.1 m; None when the chest is out of view."""
        mask, robot = self.person_mask(frame)
        pts = robot[mask]
        return self._chest(pts)

    def _chest(self, pts: np.ndarray) -> np.ndarray | None:
        band = pts[_within(pts[:, 2], self.chest_band_m)]
        if len(band) < 10:
            return None
        return np.array([np.median(band[:, 0]), np.percentile(band[:, 1], 10) + 0.1, np.median(band[:, 2])])

    def detect(self, frame: Frame) -> np.ndarray:
        mask, robot = self.person_mask(frame)
        pts = robot[mask]
        chest = self._chest(pts)
        candidates = pts
        k = self.stride
        if chest is not None:
            front = chest[1] - 0.1
            side = pts[:, 0] - chest[0]  # the human faces the robot: their right is robot -x
            # beside the body only below the chest (shoulders stick out sideways too)
            below = pts[:, 2] < self.chest_band_m[0]
            sticks_out = ((np.abs(side) > self.lateral_m) & below) | (pts[:, 1] < front - self.forward_m)
            preferred = {"right": side < 0, "left": side > 0, "any": np.ones(len(pts), bool)}[self.hand]
            for pick in (sticks_out & preferred, sticks_out):
                if pick.sum() * k * k >= 20:
                    candidates = pts[pick]
                    break
        tip = candidates[int(np.argmin(candidates[:, 1]))]
        near = candidates[np.sum((candidates - tip) ** 2, axis=1) < self.tip_radius_m**2]
        return self.mount.to_camera(near.mean(axis=0))


class PixelInitializer(Initializer):
    """A user-given depth pixel (u, v), deprojected with its depth."""

    name = "pixel"

    def __init__(self, u: int, v: int) -> None:
        self.u, self.v = int(u), int(v)

    def detect(self, frame: Frame) -> np.ndarray:
        intr = frame.intrinsics
        if not (0 <= self.u < intr.width and 0 <= self.v < intr.height):
            raise InitError(f"init pixel ({self.u},{self.v}) is outside the {intr.width}x{intr.height} depth image")
        z = float(depth_to_meters(frame.depth[self.v : self.v + 1, self.u : self.u + 1], frame.depth_scale)[0, 0])
        if not z > 0:
            raise InitError(f"init pixel ({self.u},{self.v}) has no depth (a hole in the depth image)")
        return deproject_pixel(intr, self.u, self.v, z)


class AsyncInitializer(Initializer):
    """Run ``inner.detect`` on a worker thread; the tracker buffers frames until it is done."""

    def __init__(self, inner: Initializer) -> None:
        self.inner = inner
        self.name = f"async({inner.name})"

    def detect(self, frame: Frame) -> np.ndarray:
        return self.inner.detect(frame)

    def begin(self, frame: Frame) -> InitJob:
        job = InitJob(frame)

        def work():
            try:
                job.finish(position=self.inner.detect(frame))
            except InitError as exc:
                job.finish(error=exc)
            except Exception as exc:  # a detector bug must not hang the tracker
                job.finish(error=InitError(f"{self.inner.name} initializer failed: {exc}"))

        threading.Thread(target=work, name="otpviz-init", daemon=True).start()
        return job


def _within(a: np.ndarray, lohi: tuple[float, float]) -> np.ndarray:
    return (a >= lohi[0]) & (a <= lohi[1])
