"""A body tracker on depth: the person as one blob of a coarse depth grid, followed from frame
to frame, and their chest, height, heading and shoulders in the robot frame.

Per frame, on a coarse grid (each cell the nearest depth of its k x k block): deproject into the
robot frame, keep what lies inside the interaction volume above the floor, cut the grid at depth
jumps, label the blobs and take the one the track predicts (nearest to the predicted chest; the
tallest big blob only when the track starts). The chest is the torso band's median (a reaching arm is a minority of its points) pushed
back by the torso's depth, at a fixed share of the person's height. The height is learnt while the
head is in view and kept when a close person's head leaves the image. Where the torso is cut by the
edge of the image the chest is predicted from the track instead. Heading is the walking direction
and the direction to the robot (people walking past face it partly); standing people face the
robot.

Robot frame throughout: meters, z up, y from the robot towards the human; times in seconds.
"""

from __future__ import annotations

import math
import statistics
import time
from collections import deque
from dataclasses import dataclass, field
from enum import Enum

import cv2
import numpy as np

from otpviz.geometry import CameraMount, Intrinsics, column_medians, points_on_rays, ray_table, within
from otpviz.kinematics import least_squares_velocity, push_window
from otpviz.tracking.hand import depth_to_meters


class BodyStatus(str, Enum):
    TRACKED = "tracked"  # the chest is measured in this frame
    PARTIAL = "partial"  # the torso is cut by the image's edge: the chest is the track's prediction
    LOST = "lost"  # no person in view


@dataclass(frozen=True)
class BodyConfig:
    """Body tracker parameters; lengths in m, speeds in m/s, times in s."""

    x_m: tuple[float, float] = (-2.5, 2.5)  # where a person can be, robot frame
    y_m: tuple[float, float] = (0.15, 4.5)
    z_m: tuple[float, float] = (0.25, 2.3)  # above floor noise, below the ceiling
    grid_width_px: int = 106  # the coarse grid is about this wide (stride 4 at 424x240, 6 at 640x480)
    edge_m: float = 0.6  # a depth jump larger than this between grid neighbours separates blobs
    min_area_m2: float = 0.08  # a person's blob covers at least this much (a head and shoulders)
    #: a blob this big is part of a person in view (a hand and forearm: some 0.03 m²). Dev
    #: renders, seed 0: visible frames lost 3.05 -> 2.64 % with a tracked hand kept there,
    #: 2.62 % with 0.005 m², 2.70 % with 0.02 m²
    min_part_m2: float = 0.01
    max_jump_m: float = 0.6  # the tracked blob's chest lies this close to the prediction
    #: "height" is the 99th percentile of the person's heights (the top of the head, less its
    #: noisy edge); the BODY_34 joints as shares of it, measured on dev renders:
    chest_ratio: float = 0.80  # the chest joint
    band: tuple[float, float] = (0.68, 0.86)  # the torso band the chest is measured on
    shoulder_ratio: float = 0.905  # the shoulders
    shoulder_half_width: float = 0.105  # half the shoulder width
    torso_depth_m: float = 0.16  # the chest's axis lies this far behind the torso's visible surface
    arm_radius_m: float = 0.12  # band points this close to a reaching arm (shoulder to hand) are not torso
    reach_ahead_m: float = 0.25  # a hand this far in front of the chest reaches out
    still_mps: float = 0.3  # a person slower than this stands still
    #: a standing person's chest is held while they reach, until the measured one has moved
    #: this far towards or away from the robot: they walked off with the arm still out. Dev
    #: renders (seeds 0-3), chest p95 13.9-15.2 -> 12.6-12.7 cm; held for good, the chest of
    #: motion_normal_52 stayed 50 cm behind its walker for 0.9 s
    hold_m: float = 0.10
    default_height_m: float = 1.6  # until the head has been seen (dev renders: a median 1.57)
    velocity_window_s: float = 0.5  # chest velocity: least-squares slope over this span
    heading_speed_mps: float = 0.6  # from this walking speed on, the heading leans on the walking direction
    max_predict_s: float = 1.0  # a cut torso is predicted at most this long
    #: a torso cut by one edge of the image has its chest this far beyond the inner edge of what
    #: is in view (m, across the camera's view): dev and dev-variation renders, seed 0, 10th-90th
    #: percentile 0.13-0.44 m. The offset a cut starts with is kept within it, then held
    cut_offset_m: tuple[float, float] = (0.13, 0.45)

    def __post_init__(self) -> None:
        ok = (
            self.x_m[0] < self.x_m[1] and self.y_m[0] < self.y_m[1] and 0.0 <= self.z_m[0] < self.z_m[1]
            and 16 <= self.grid_width_px <= 4096 and 0.01 <= self.edge_m <= 5.0
            and 0.0 < self.min_part_m2 <= self.min_area_m2 < 5.0
            and 0.05 <= self.max_jump_m <= 5.0 and 0.3 < self.chest_ratio < 1.0 and 0.0 < self.band[0] < self.band[1] < 1.0
            and 0.0 <= self.torso_depth_m <= 0.5 and 0.5 <= self.default_height_m <= 2.5 and self.velocity_window_s > 0
            and 0.0 <= self.hold_m <= 2.0 and 0.0 <= self.cut_offset_m[0] <= self.cut_offset_m[1] <= 2.0
        )
        if not ok:
            raise ValueError("body config: absurd parameter value")


@dataclass
class BodyEstimate:
    """The person in one frame, robot frame (m, m/s). ``mask`` marks the person's pixels on the
    coarse grid of every ``stride``-th pixel, whose robot-frame points are ``points``."""

    t: float
    status: BodyStatus
    chest: np.ndarray | None = None
    velocity: np.ndarray | None = None  # of the chest, horizontal (z = 0)
    standing: bool = False  # slower than the config's still_mps
    heading: np.ndarray | None = None  # unit horizontal vector the person faces
    height_m: float | None = None
    left_shoulder: np.ndarray | None = None
    right_shoulder: np.ndarray | None = None
    stride: int = 1
    mask: np.ndarray | None = field(default=None, repr=False)  # (H/stride, W/stride) bool
    points: np.ndarray | None = field(default=None, repr=False)  # (H/stride, W/stride, 3)
    depth: np.ndarray | None = field(default=None, repr=False)  # (H/stride, W/stride) camera z, m
    processing_ms: float = 0.0
    reason: str = ""
    in_view: bool = False  # a person is in view, even where their torso is cut, or only an arm is, and not tracked

    @property
    def right(self) -> np.ndarray | None:
        """The person's right, a unit horizontal vector (heading x up)."""
        return None if self.heading is None else np.array([self.heading[1], -self.heading[0], 0.0])

    def ahead_m(self, point_m) -> float:
        """How far a robot-frame point lies in front of the chest, horizontally along the heading (m)."""
        return float((np.asarray(point_m, float) - self.chest)[:2] @ self.heading)


class BodyTracker:
    """``update(frame)`` gives a :class:`BodyEstimate` for every depth frame."""

    def __init__(self, mount: CameraMount | None = None, config: BodyConfig | None = None, robot_m=None,
                 chest_height_m: float | None = None) -> None:
        """``robot_m``: the robot's chest (default: the camera); ``chest_height_m``: the person's
        chest height if known (a sidecar's initial human position), which places the chest and
        shoulders until the head has been seen."""
        self.mount = mount or CameraMount()
        self.config = config or BodyConfig()
        self._default_height = self.config.default_height_m if chest_height_m is None else chest_height_m / self.config.chest_ratio
        self.robot = np.asarray(self.mount.position_m if robot_m is None else robot_m, dtype=float)
        self._origin = np.asarray(self.mount.position_m, np.float32)  # float32: the grid stays float32
        self._rays = self._rays_for = None
        self._heights: deque[float] = deque(maxlen=30)
        self._height = 0.0  # the median of _heights
        self._chests: deque[tuple[float, float, float, float]] = deque()
        self._last: BodyEstimate | None = None
        self._measured_t = -math.inf
        self._cut_offset_m: float | None = None  # a cut torso's chest beyond its inner edge, while cut

    # -- per frame ---------------------------------------------------------------------------

    def update(self, depth: np.ndarray, depth_scale: float, intr: Intrinsics, t: float, hand_m=None) -> BodyEstimate:
        """The body on one depth frame (device time ``t``, s); ``hand_m`` is where the hand was
        last seen (robot frame), if it is tracked, so that its arm is not taken for torso."""
        started = time.perf_counter()
        est = self._estimate(depth, depth_scale, intr, float(t), hand_m)
        est.processing_ms = (time.perf_counter() - started) * 1000.0
        self._last = est
        return est

    def _estimate(self, depth, depth_scale, intr, t, hand_m=None) -> BodyEstimate:
        cfg = self.config
        k = self.stride(intr)
        z = block_min_depth(depth, depth_scale, k)
        n, labels, pts = grid_blobs(z, self._robot_rays(intr), self._origin, (cfg.x_m, cfg.y_m, cfg.z_m), cfg.edge_m)
        lost = BodyEstimate(t=t, status=BodyStatus.LOST, stride=k, points=pts, depth=z)
        if n <= 1:
            return self._lose(lost, "no person in view: nothing inside the interaction volume")
        # area in m² at each pixel's depth: a person far away has few pixels
        area = np.bincount(labels.ravel(), weights=(z * z).ravel(), minlength=n) * (k * k / (intr.fx * intr.fy))
        big = [j for j in range(1, n) if area[j] >= cfg.min_area_m2]
        if not big:
            # an arm reaching in from a person beside the view is not a person, but it is in view
            lost.in_view = bool(area[1:].max() >= cfg.min_part_m2)
            return self._lose(lost, f"no person in view: the largest blob covers {area[1:].max():.3f} m²")
        track_v = self._velocity()  # of the track so far: once a frame, it is all Python
        label = self._pick(big, labels, pts, track_v)
        if label is None:
            return self._lose(lost, "the tracked person left: no blob near where they were going")
        mask = labels == label
        body = pts[mask]
        if not mask[0].any():  # the head is in view
            zs = body[:, 2]
            self._heights.append(float(np.partition(zs, int(0.99 * (len(zs) - 1)))[int(0.99 * (len(zs) - 1))]))
            self._height = statistics.median(self._heights)  # np.median on a deque costs 20x more
        height = self._height if self._heights else self._default_height
        band = (body[:, 2] >= cfg.band[0] * height) & (body[:, 2] <= cfg.band[1] * height)
        predicted = self._predict(t, track_v)
        last = self._last
        reaching = hand_m is not None and last is not None and last.chest is not None and self._reaching(last, hand_m)
        if reaching:
            # an arm reaching out across the band is not torso: leave out what lies near the
            # segment from the shoulder to where the hand was last seen (a hanging arm stays:
            # it is always there, and the torso's depth offset allows for it)
            arm = _near_segment(body, last.right_shoulder, np.asarray(hand_m, float), cfg.arm_radius_m)
            if (band & ~arm).sum() >= 8:
                band &= ~arm
        est = BodyEstimate(t=t, status=BodyStatus.TRACKED, height_m=height, stride=k, mask=mask, points=pts, depth=z,
                           in_view=True)
        cut_side = bool(mask[:, 0].any() or mask[:, -1].any())
        cut_at = self._torso_cut(mask, pts, height) if cut_side else ()
        cut = band.sum() < 8 or bool(cut_at)
        if cut:
            # what is in view of a cut torso lies to one side of its axis: predict, and with no
            # track yet say the torso is not in view rather than guess
            if predicted is None:
                lost.in_view = True
                return self._lose(lost, "the person's torso is not in view (cut by the edge of the image)")
            chest = predicted
            if len(cut_at) == 1 and band.sum() >= 8:
                chest = self._cut_chest(body[band], predicted, cut_at[0])
                self._measured_t = t
        else:
            front = column_medians(body[band])
            ray = front[:2] - np.asarray(self.mount.position_m[:2])
            chest = np.array([*(front[:2] + cfg.torso_depth_m * ray / max(np.linalg.norm(ray), 1e-6)), cfg.chest_ratio * height])
            if reaching and predicted is not None and last.standing:
                # a person standing still while reaching stays where they are: the arm in front
                # hides part of the torso and would pull its median sideways. Not once the
                # measured chest has left along the heading: the held chest's velocity is its
                # own, so a person who walks off with the arm out would be held for good
                if abs(float((chest[:2] - predicted[:2]) @ last.heading)) <= cfg.hold_m:
                    chest[:2] = predicted[:2]
            self._measured_t, self._cut_offset_m = t, None
        if cut:
            est.status, est.reason = BodyStatus.PARTIAL, "the torso is cut by the edge of the image"
        push_window(self._chests, (t, *chest.tolist()), self.config.velocity_window_s)
        est.chest = chest
        est.velocity = self._velocity()
        est.standing = float(np.hypot(est.velocity[0], est.velocity[1])) < cfg.still_mps
        est.heading = self._update_heading(chest, est.velocity)
        right = est.right
        up = cfg.shoulder_ratio * height - chest[2]
        half = cfg.shoulder_half_width * height
        est.right_shoulder = chest + right * half + [0.0, 0.0, up]
        est.left_shoulder = chest - right * half + [0.0, 0.0, up]
        return est

    # -- pieces ------------------------------------------------------------------------------

    def stride(self, intr: Intrinsics) -> int:
        return max(1, int(round(intr.width / self.config.grid_width_px)))

    def _robot_rays(self, intr: Intrinsics) -> np.ndarray:
        """(3, H/k, W/k) robot-frame ray of each grid pixel, scaled so depth z along it is the
        robot-frame offset from the camera (one matmul per camera)."""
        if self._rays_for != intr:
            k = self.stride(intr)
            rays = ray_table(intr)[k // 2 :: k, k // 2 :: k][: intr.height // k, : intr.width // k]
            self._rays, self._rays_for = self.mount.robot_rays(rays), intr
        return self._rays

    def _pick(self, big: list[int], labels: np.ndarray, pts: np.ndarray, track_v: np.ndarray) -> int | None:
        """The tracked person's blob: nearest the predicted chest; at the start, the tallest."""
        predicted = self._predict(self._last.t + 1e-3, track_v) if self._last is not None and self._chests else None
        best, best_score = None, math.inf
        flat = pts.reshape(-1, 3)
        for j in big:
            if predicted is None:
                zs = pts[..., 2][labels == j]
                score = -float(zs.max() - zs.min())  # a table top can have more pixels than a person
            else:
                cells = np.flatnonzero(labels == j)
                xy = flat[cells[:: max(1, len(cells) // 200)], :2]
                score = float(np.min(np.sum((xy - predicted[:2]) ** 2, axis=1)))
                if score > self.config.max_jump_m**2:
                    continue
            if score < best_score:
                best, best_score = j, score
        return best

    def _reaching(self, last: BodyEstimate, hand_m) -> bool:
        """Whether the hand reaches out in front of the body (robot frame, horizontal)."""
        return last.ahead_m(hand_m) > self.config.reach_ahead_m

    def _torso_cut(self, mask: np.ndarray, pts: np.ndarray, height: float) -> tuple[int, ...]:
        """The image edges the torso band's pixels touch: -1 left, +1 right (none: not cut)."""
        zs = pts[..., 2]
        band = mask & (zs >= self.config.band[0] * height) & (zs <= self.config.band[1] * height)
        return tuple(side for side, column in ((-1, 0), (1, -1)) if band[:, column].any())

    def _cut_chest(self, torso: np.ndarray, predicted: np.ndarray, side: int) -> np.ndarray:
        """The chest of a torso cut by one edge of the image (``side``: -1 left, +1 right), from
        its visible band points ``torso`` (robot frame, m): at the visible surface's range from
        the camera plus ``torso_depth_m``, and beyond the torso's inner edge (the one in view) by
        as much as the track's prediction was when the cut began (kept within ``cut_offset_m``).
        The inner edge moves with the person; the prediction alone drifts on with a person who
        stops (a hesitant person at the edge of the view)."""
        cam = np.asarray(self.mount.position_m[:2])
        yaw = math.radians(self.mount.yaw_deg)
        forward, right = np.array([-math.sin(yaw), math.cos(yaw)]), np.array([math.cos(yaw), math.sin(yaw)])
        d = torso[:, :2] - cam
        bearing = np.arctan2(d @ right, d @ forward)  # rad, positive to the camera's right
        range_m = float(np.median(np.hypot(d[:, 0], d[:, 1]))) + self.config.torso_depth_m
        inner = float(np.percentile(bearing, 5 if side > 0 else 95))
        if self._cut_offset_m is None:
            p = predicted[:2] - cam
            lo, hi = self.config.cut_offset_m
            self._cut_offset_m = min(max(side * (math.atan2(p @ right, p @ forward) - inner) * range_m, lo), hi)
        b = inner + side * self._cut_offset_m / range_m
        xy = cam + range_m * (math.cos(b) * forward + math.sin(b) * right)
        return np.array([xy[0], xy[1], predicted[2]])

    def _predict(self, t: float, v: np.ndarray) -> np.ndarray | None:
        """The chest at ``t`` from the track at its velocity ``v``, if measured recently."""
        if not self._chests or t - self._measured_t > self.config.max_predict_s:
            return None
        t_last, *last = self._chests[-1]
        return np.asarray(last) + v * (t - t_last)

    def _velocity(self) -> np.ndarray:
        v = least_squares_velocity(self._chests)
        v[2] = 0.0
        return v

    def _update_heading(self, chest: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """Between the walking direction and the direction to the robot, the walking direction
        weighted twice once the person walks at ``heading_speed_mps`` (dev skeletons, against
        the shoulders' facing: median 11 degrees off, 95 % within 31; the walking direction
        alone: 13 and 40; facing the robot alone: 31 and 85)."""
        to_robot = self.robot[:2] - chest[:2]
        to_robot /= max(float(np.linalg.norm(to_robot)), 1e-6)
        speed = float(np.hypot(velocity[0], velocity[1]))
        walk = 2.0 * min(speed / self.config.heading_speed_mps, 1.0) * velocity[:2] / max(speed, 1e-6)
        h = walk + to_robot
        return h / max(float(np.linalg.norm(h)), 1e-6)

    def _lose(self, est: BodyEstimate, reason: str) -> BodyEstimate:
        est.reason = reason
        self._chests.clear()
        self._cut_offset_m = None
        return est


def grid_blobs(z: np.ndarray, ray_planes: np.ndarray, origin: np.ndarray, box, edge_m: float):
    """The blobs of a depth grid: (n, labels) of OpenCV's 4-connected components, and the
    grid's robot-frame points (H, W, 3). ``z``: camera depth (m, 0 = none) along the rays
    ``ray_planes`` (:meth:`CameraMount.robot_rays`) from ``origin`` (the camera, robot frame);
    ``box``: the x, y, z ranges (m, robot frame) where the blobs lie. Neighbours more than
    ``edge_m`` apart in depth are cut apart, so surfaces touching in the image separate."""
    planes = points_on_rays(ray_planes, z, origin)
    inside = z > 0
    for plane, lohi in zip(planes, box):
        inside &= within(plane, lohi)
    jump = np.zeros_like(inside)
    jump[:, 1:] |= np.abs(np.diff(z, axis=1)) > edge_m
    jump[1:, :] |= np.abs(np.diff(z, axis=0)) > edge_m
    # without stats: they cost twice the labelling
    n, labels = cv2.connectedComponents((inside & ~jump).view(np.uint8), connectivity=4)
    return n, labels, np.stack(planes, axis=-1)


def _near_segment(pts: np.ndarray, a: np.ndarray, b: np.ndarray, radius_m: float) -> np.ndarray:
    """Which of the points (N, 3) lie within ``radius_m`` of the segment from ``a`` to ``b``."""
    ab = b - a
    s = np.clip((pts - a) @ ab / max(float(ab @ ab), 1e-9), 0.0, 1.0)
    return np.sum((pts - a - s[:, None] * ab) ** 2, axis=1) < radius_m**2


def block_min_depth(depth: np.ndarray, depth_scale: float, k: int) -> np.ndarray:
    """(H/k, W/k) camera depth (m, 0 = none): the nearest valid depth of each k x k block. The
    nearest, not a sample: a forearm 2-3 blocks wide stays whole, where every k-th pixel would
    break it at the holes along its edges."""
    h, w = depth.shape[0] // k, depth.shape[1] // k
    if depth.dtype == np.uint16:
        # in units minus one, "no data" (0) wraps to the largest value, so a minimum skips it;
        # plus one wraps it back to 0. Row by row: one whole-image temporary costs more than
        # the minima
        def row(i):
            return depth[i : h * k : k, : w * k] - np.uint16(1)
    else:
        z = depth_to_meters(depth[: h * k, : w * k], depth_scale)
        z[z <= 0] = np.inf

        def row(i):
            return z[i::k]
    # k strided minima a side: half the time of a k x k erosion, which computes every pixel
    rows = row(0).copy()
    for i in range(1, k):
        np.minimum(rows, row(i), out=rows)
    near = rows[:, 0::k].copy()
    for i in range(1, k):
        np.minimum(near, rows[:, i::k], out=near)
    if depth.dtype == np.uint16:
        near += np.uint16(1)
        return near.astype(np.float32) * np.float32(depth_scale)
    near[~np.isfinite(near)] = 0.0
    return near
