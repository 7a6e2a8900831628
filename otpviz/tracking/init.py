"""Hand initializers behind one small interface, and an asynchronous wrapper for slow ones.

An initializer's :meth:`begin` takes a frame and returns an :class:`InitJob`; the job says when it
is done and then gives the hand position (camera frame, m) or raises :class:`InitError`. Instant
initializers return a finished job; :class:`AsyncInitializer` runs a slow detector (like the
paper's OpenPose step, 0.3-0.4 s) on a worker thread while the tracker buffers frames.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import cv2
import numpy as np

from otpviz.geometry import CameraMount, Intrinsics, column_medians, deproject_pixel, project, ray_table, within
from otpviz.tracking.body import BodyConfig, BodyStatus, grid_blobs
from otpviz.tracking.hand import depth_to_meters, left_band_px
from otpviz.types import HANDS, Frame


class InitError(Exception):
    """No hand could be found in this frame; the message says why."""


class InitJob:
    """A (possibly running) initialization on one frame."""

    def __init__(self, frame: Frame) -> None:
        self.frame = frame
        self._done = threading.Event()
        self.body = None  # the body estimate on ``frame``, if any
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

    def detect(self, frame: Frame, body=None) -> np.ndarray:
        """The hand on ``frame`` (camera frame, m); ``body`` is the body tracker's estimate on
        it, for initializers that use one. Raises InitError when there is none."""
        raise NotImplementedError

    def reanchor(self, frame: Frame, body=None, current=None) -> np.ndarray | None:
        """A confident fresh hand position (camera frame, m) for a tracker that may have drifted
        from ``current`` (camera frame), or None. Only initializers that look at the whole
        person can say; a fixed pixel cannot."""
        return None

    def implausible(self, position_cam: np.ndarray, body=None) -> str:
        """Why a tracked position (camera frame, m) cannot be the hand, or "" if it can."""
        return ""

    def inside_surface(self, position_cam: np.ndarray, body=None) -> str:
        """Why a tracked position (camera frame, m) lies inside a surface (the middle of a
        forearm, a thigh, the torso) rather than at the free end of an arm, or "" if it may be a
        hand. Only initializers that look at the whole person can say."""
        return ""

    def arm_root(self, body=None) -> np.ndarray | None:
        """The tracked hand's shoulder (camera frame, m) on a tracked body, or None."""
        return None

    def cut_by_border(self, position_cam: np.ndarray, region_cam: np.ndarray, body, intr: Intrinsics) -> str:
        """Why a tracked hand region (camera-frame points) is an arm cut by the image's border,
        its hand beyond it ("" if it is not)."""
        return ""

    def behind_surface(self, position_cam: np.ndarray, behind_cam: np.ndarray, body=None) -> str:
        """Why a tracked position (camera frame) is an arm running on behind a nearer surface, its
        hand out of sight ("" if it is not); ``behind_cam``: the region's points where it does
        (:attr:`HandEstimate.behind`)."""
        return ""

    def begin(self, frame: Frame, body=None) -> InitJob:
        job = InitJob(frame)
        try:
            return job.finish(position=self.detect(frame, body))
        except InitError as exc:
            return job.finish(error=exc)


@dataclass(frozen=True)
class InteractionVolume:
    """Where a person can be, robot frame (m): x and y ranges, height range."""

    x_m: tuple[float, float] = (-1.5, 1.5)
    y_m: tuple[float, float] = (0.25, 3.5)
    z_m: tuple[float, float] = (0.6, 2.2)  # above the knees


class DepthInitializer(Initializer):
    """The person is the tallest of the big connected blobs inside the interaction volume (depth
    discontinuities above ``edge_m`` separate blobs: furniture well behind the person does not
    join, while a hand reaching towards the camera, 0.3 m in front of its own forearm, does).

    The hand is an end of an arm: of the blob points that stick out of the torso, sideways by
    more than ``lateral_m`` from the torso's vertical axis (below the chest) or forwards by more
    than ``forward_m`` from the torso's front, those on the ``hand`` side ("right", "left" or
    "any"), and of those the one farthest from that side's shoulder. The result is the mean of
    the blob points within ``tip_radius_m`` of it. Parts sticking out that are bigger than
    ``max_limb_m2`` are furniture, not arms. With no hand on that side it takes the other hand if it
    reaches forwards (its point nearest the robot); otherwise there is no hand in view. With no
    chest in view it takes the blob's point nearest the robot."""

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
        max_limb_m2: float = 0.06,
        arm_reach_m: float = 0.75,
        min_reach_m: float = 0.25,
        core_radius_m: float = 0.21,
        hang_m: float = 0.68,
        rise_m: float = 0.1,
        axis_weight: float = 2.0,
        slack_m: float = 0.05,
        better_by_m: float = 0.2,
        reach_slack_m: float = 0.25,
        min_lateral_m: float = 0.0,
    ) -> None:
        if hand not in HANDS:
            raise ValueError(f"hand must be right, left or any, got {hand!r}")
        self.mount = mount or CameraMount()
        self.volume = volume
        self.edge_m = edge_m
        self.min_blob_px = min_blob_px
        self.tip_radius_m = tip_radius_m
        self.lateral_m, self.forward_m, self.chest_band_m, self.hand = lateral_m, forward_m, chest_band_m, hand
        #: a part sticking out of the torso larger than this (image area, m² at its depth) is
        #: furniture joined to the person, not a forearm and hand (about 0.03 m²)
        self.max_limb_m2 = max_limb_m2
        #: work on every stride-th pixel (at 424 pixels wide; the same angle at other widths): a
        #: person is big (coarser strides pick worse tips)
        self.stride = stride
        #: with a tracked body: the hand lies within arm_reach_m of its shoulder (dev skeletons:
        #: at most 0.65-0.70 m to the hand's centre) and at least min_reach_m from it; torso,
        #: hips and thighs lie within core_radius_m of the body's vertical axis (dev: the hand's
        #: centre lies 0.39 m from it, 5 % nearer than 0.24 m; hips and knees 95 % within 0.22 m)
        self.arm_reach_m, self.min_reach_m = arm_reach_m, min_reach_m
        self.core_radius_m = core_radius_m
        #: nothing of a hand hangs lower than this below its shoulder (dev: the hand's centre at
        #: most 0.64 m, the fingertips some 5 cm lower): lower is a leg
        self.hang_m = hang_m
        #: nor does its centre rise higher than this above its shoulder (dev and dev-variation
        #: skeletons: at most 0.0 and 0.05 m): higher is the head, which leans out in front of
        #: the chest's axis beyond the core while walking. Renders, seeds 0 / 1: the hand hidden
        #: but reported tracked on dev 7.0 / 7.3 -> 6.1 / 6.5 %, on dev-variation 21.6 / 22.1 ->
        #: 19.8 / 21.1 %; the hand in view lost +0.1 points (the head, tracked before)
        self.rise_m = rise_m
        #: the end of the arm is far from the shoulder and, weighted this much more, from the
        #: body's axis (dev renders: 80 % of the visible hands found within 10 cm, against 60 %
        #: for the distance from the shoulder alone)
        self.axis_weight = axis_weight
        #: a tracked hand is implausible only beyond every limit widened by this (the hand's
        #: centre lies some 5 cm inside its surface, and the shoulders are estimates)
        self.slack_m = slack_m
        #: the reach most of all: the shoulder is placed from the height, which a person too
        #: close for the head to be in view never shows
        self.reach_slack_m = reach_slack_m
        self.better_by_m = better_by_m
        #: a hand on its side lies at least this far out from the chest across the heading (m).
        #: Not 10 cm into the other side, as before: the other hand swings forwards there while
        #: walking, and it was taken for the hand while the hand was behind the body, and even
        #: while it could be seen. Renders, seeds 0 / 1, against -0.1 m: dev, the hand hidden but
        #: reported tracked 10 / 10 -> 7 / 7 %, every tracked frame's error p95 36 / 36 -> 27 / 26
        #: cm, the hand in view lost 2.3 / 2.2 -> 2.5 / 2.6 %; dev-variation 26 / 26 -> 22 / 22 %,
        #: 46 / 47 -> 44 / 45 cm, 4.3 / 4.8 -> 5.3 / 5.6 %. +0.05 m lost more still in view
        #: (dev-variation seed 0: 6.2 %)
        self.min_lateral_m = min_lateral_m
        self._rays, self._rays_for = None, None

    def person_mask(self, frame: Frame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(mask of the person blob, robot-frame points (..., 3), depth (m)), on every stride-th
        pixel."""
        k = self._k(frame.intrinsics)
        z = depth_to_meters(frame.depth[::k, ::k], frame.depth_scale)
        vol = self.volume
        n, labels, robot = grid_blobs(z, self._robot_rays(frame.intrinsics), self.mount.position_m,
                                      (vol.x_m, vol.y_m, vol.z_m), self.edge_m)
        if n <= 1:
            raise InitError("no person in view: nothing inside the interaction volume")
        areas = np.bincount(labels.ravel(), minlength=n)[1:]
        if areas.max() * k * k < self.min_blob_px:
            raise InitError(f"no person in view: largest blob has {areas.max() * k * k} px")
        # of the big blobs, the person is the tallest: a table top can have more pixels
        height = robot[..., 2]
        best, best_extent = 0, -1.0
        for label in 1 + np.flatnonzero(areas * k * k >= self.min_blob_px):
            zs = height[labels == label]
            extent = float(zs.max() - zs.min())
            if extent > best_extent:
                best, best_extent = label, extent
        return labels == best, robot, z

    def _k(self, intr) -> int:
        """The pixel step: ``stride`` at 424 pixels wide, the same angle at other widths."""
        return max(1, int(round(self.stride * intr.width / 424)))

    def _robot_rays(self, intr) -> np.ndarray:
        """(3, H/k, W/k) robot-frame direction of each stride-th pixel's ray, scaled so that
        depth z (m) along it is the robot-frame offset from the camera (one matmul per camera)."""
        if self._rays_for != intr:
            k = self._k(intr)
            self._rays, self._rays_for = self.mount.robot_rays(ray_table(intr)[::k, ::k]), intr
        return self._rays

    def body_position(self, frame: Frame) -> np.ndarray | None:
        """The person's chest (robot frame, m): blob points in the chest band, median x and z,
        front y + 0.1 m; None when the chest is out of view."""
        mask, robot, _ = self.person_mask(frame)
        return self._chest(robot[mask])

    def _chest(self, pts: np.ndarray) -> np.ndarray | None:
        # medians: an arm reaching across the chest band is a minority of its points
        band = pts[within(pts[:, 2], self.chest_band_m)]
        if len(band) < 10:
            return None
        x, y, z = column_medians(band)
        return np.array([x, y + 0.1, z])

    def detect(self, frame: Frame, body=None) -> np.ndarray:
        if _usable(body):
            return self.mount.to_camera(self.hand_on_body(body, intr=frame.intrinsics))
        return self._tip(frame, strict=False)

    def reanchor(self, frame: Frame, body=None, current=None) -> np.ndarray | None:
        """Only a hand that sticks out of the torso on the tracked side: falling back to the other
        hand or to the nearest point would swap a drifting track for a wrong one. A person
        standing still (the paper's setting, facing the robot) is searched as such first, then on
        the tracked body. On a tracked body only a hand that is clearly more the end of the arm
        than ``current`` (camera frame, the tracked hand) counts, by ``better_by_m`` of the score,
        and never one well below a hand that reaches out (:func:`_reaching_over`)."""
        found = None
        try:
            if not _usable(body) or body.standing:
                found = self._tip(frame, strict=True)
                if not _usable(body):
                    return found
                found = self.mount.to_robot(found)
        except InitError:
            if not _usable(body):
                return None
        if found is None:
            try:
                # a hand on the tracked side only: with the heading known to some 30 degrees, the
                # other hand swinging forwards while walking looks like a hand reaching across
                found = self.hand_on_body(body, across=current is None, intr=frame.intrinsics)
            except InitError:
                return None
        if current is not None:
            sides = self._sides()
            p = self.mount.to_robot(current)[None]
            if _reaching_over(body, p[0], found):
                return None
            now = max(float(np.where(ok, sc, -np.inf)[0]) for ok, sc in (self._arm_score(body, p, s) for s in sides))
            new = max(float(self._arm_score(body, found[None], s)[1][0]) for s in sides)
            if new < now + self.better_by_m:
                return None
        return self.mount.to_camera(found)

    def hand_on_body(self, body, across: bool = True, intr: Intrinsics | None = None) -> np.ndarray:
        """The hand on a tracked body (robot frame, m): of the person's points within an arm's
        reach of the hand side's shoulder that are neither torso nor legs, the one farthest from
        that shoulder (the end of the arm), averaged over ``tip_radius_m``. Torso, hips and
        thighs are what lies within ``core_radius_m`` of the body's vertical axis (a horizontal
        distance: the heading is only known to some 30 degrees). A point with the body
        continuing below it is a knee or a thigh in a stride, not a hand, nor is an end at the
        border of the depth image (``intr``: its intrinsics; without them this is not checked;
        ``across``: see :meth:`_arm_score`)."""
        pts = body.points[body.mask]
        cut = None if intr is None else _at_border(body, intr)[body.mask]
        best = None
        for side in self._sides():
            ok, score = self._arm_score(body, pts, side, across=across)
            if ok.sum() < 3:
                continue
            arm, arm_score, arm_cut = pts[ok], score[ok], None if cut is None else cut[ok]
            for i in np.argsort(-arm_score)[:TIP_CANDIDATES]:
                hand = self._hand_at(pts, arm, arm[i], body.chest, arm_cut)
                if hand is not None:
                    if best is None or arm_score[i] > best[0]:
                        best = (arm_score[i], hand)
                    break
        if best is None:
            raise InitError(f"no {self.hand} hand in view: no arm reaches out of the tracked body")
        return best[1]

    def _hand_at(self, pts: np.ndarray, arm: np.ndarray, tip: np.ndarray, body_axis: np.ndarray,
                 arm_cut: np.ndarray | None = None) -> np.ndarray | None:
        """The hand at the end of an arm ``tip`` (robot frame): the mean of the arm's points
        within ``tip_radius_m`` of it, or None where that is no hand: too few points (flying
        pixels behind a silhouette join the blob sparsely, far from the body's axis), the image's
        border within CUT_RADIUS_M (``arm_cut``, per arm point: a thigh or a forearm cut by the
        border ends there too), or the body (``pts``) continuing below it like a leg."""
        d2 = np.sum((arm - tip) ** 2, axis=1)
        near = arm[d2 < self.tip_radius_m**2]
        if len(near) < TIP_MIN_POINTS or (arm_cut is not None and arm_cut[d2 < CUT_RADIUS_M**2].any()):
            return None
        hand = near.mean(axis=0)
        return None if _on_leg(pts, hand, body_axis) else hand

    def _sides(self) -> tuple[str, ...]:
        """The sides a hand is sought on: ``hand``, or both for "any"."""
        return ("right", "left") if self.hand == "any" else (self.hand,)

    def _nearest_shoulder(self, body, p: np.ndarray) -> tuple[np.ndarray, float]:
        """(the shoulder of the sides sought nearest ``p``, its distance from ``p``), robot frame (m)."""
        shoulder = min((_shoulder(body, s) for s in self._sides()), key=lambda sh: float(np.linalg.norm(p - sh)))
        return shoulder, float(np.linalg.norm(p - shoulder))

    def _arm_score(self, body, pts: np.ndarray, side: str, slack_m: float = 0.0,
                   reach_slack_m: float = 0.0, across: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(where a hand on ``side`` may be, how much like the end of that arm) for robot-frame
        points: within reach of the shoulder, no lower than a hanging hand nor higher than the
        shoulder, outside the body's core, not the other arm (on this side, or well in front: a
        hand reaching across the body); the score grows with the distance from the shoulder
        and, twice as fast, from the body's axis. ``slack_m`` widens every limit,
        ``reach_slack_m`` the reach (a tracked hand is judged more leniently than a candidate
        is chosen). Without ``across`` a hand reaching across the body does not count."""
        rel = pts - body.chest
        lateral = rel @ body.right * (1.0 if side == "right" else -1.0)
        ahead = rel[:, :2] @ body.heading
        radius = np.hypot(rel[:, 0], rel[:, 1])
        shoulder = _shoulder(body, side)
        d = np.linalg.norm(pts - shoulder, axis=1)
        # reaching across the body: in front of the chest, not out at the other side
        across = across & (ahead > 0.3 - slack_m) & (rel[:, 2] > -0.3 - slack_m) & (lateral > -0.25 - slack_m)
        ok = ((radius >= self.core_radius_m - slack_m) & ((lateral > self.min_lateral_m - slack_m) | across)
              & (d >= self.min_reach_m - slack_m) & (d <= self.arm_reach_m + reach_slack_m)
              & (pts[:, 2] >= shoulder[2] - self.hang_m - slack_m) & (pts[:, 2] <= shoulder[2] + self.rise_m + slack_m))
        return ok, d + self.axis_weight * radius

    def arm_root(self, body=None) -> np.ndarray | None:
        """The shoulder of a walking person only: a walker's hand hangs and swings beside the hip,
        where mean shift slides up the forearm; a standing person's hand (the paper's setting) is
        tracked as the paper does."""
        if not _usable(body) or self.hand == "any" or body.standing:
            return None
        return self.mount.to_camera(_shoulder(body, self.hand))

    def cut_by_border(self, position_cam: np.ndarray, region_cam: np.ndarray, body, intr: Intrinsics) -> str:
        """On a tracked body: the arm's end in view (the region's point farthest from the
        shoulder) lies at the D435's no-depth band at the image's left, and the point tracked
        lies within STUMP_REACH_M of the shoulder, so it is the forearm and the hand is in the
        band, out of sight. The other borders are left alone: stumps there lie mostly outside
        the last second before the transfer (dev renders, seed 2, replayed from per-frame
        figures: the rule at every border, at 0.4 m, lost 9.6 % of all frames instead of 7.7 %
        and left the last second's p95 at 8.7 cm instead of 7.9)."""
        if not _usable(body) or len(region_cam) == 0:
            return ""
        p = self.mount.to_robot(position_cam)
        shoulder, reach = self._nearest_shoulder(body, p)
        if reach >= STUMP_REACH_M:
            return ""
        # the arm's end in view: the region's point farthest from the shoulder
        end = region_cam[int(np.argmax(np.sum((region_cam - self.mount.to_camera(shoulder)) ** 2, axis=1)))]
        uv = project(intr, end)
        if uv is None or uv[0] - left_band_px(intr, float(end[2])) >= BAND_MARGIN_PX:
            return ""
        return (f"the {self.hand} arm runs into the image's left no-depth band {reach:.2f} m from the shoulder: "
                "the hand is in the band, out of sight")

    def behind_surface(self, position_cam: np.ndarray, behind_cam: np.ndarray, body=None) -> str:
        """See :meth:`Initializer.behind_surface`: on a tracked body, the point tracked lies
        within STUMP_REACH_M of the shoulder (a forearm, as :meth:`cut_by_border` has it) and the
        region runs on behind a nearer surface farther out from the shoulder than that point.
        Renders, seeds 0 / 1: of the tracked frames this turns `hidden` with the hand in view, 2 /
        4 of 97 / 128 on dev and 0 / 2 of 51 / 61 on dev-variation lay within 10 cm of it (median
        22-24 cm off); the hand hidden but reported tracked on dev 6.0 / 6.5 -> 5.8 / 6.3 %, on
        dev-variation 19.0 / 18.6 -> 17.6 / 17.6 %."""
        if not _usable(body) or len(behind_cam) == 0:
            return ""
        p = self.mount.to_robot(position_cam)
        shoulder, reach = self._nearest_shoulder(body, p)
        out = float(np.max(np.linalg.norm(self.mount.to_robot(behind_cam) - shoulder, axis=1)))
        if reach >= STUMP_REACH_M or out <= reach:
            return ""
        return f"the {self.hand} arm runs on behind a nearer surface {reach:.2f} m from the shoulder: the hand is out of sight"

    def implausible(self, position_cam: np.ndarray, body) -> str:
        """Why a tracked hand (camera frame) cannot be the hand of the tracked body ("" if it
        can): out of the arm's reach, inside the torso or the legs, below the hanging hand or
        above the shoulder (the head).
        Only for a tracked body; a fixed-pixel or slow initializer says nothing."""
        if not _usable(body):
            return ""
        p = self.mount.to_robot(position_cam)[None]
        sides = self._sides()
        if any(self._arm_score(body, p, side, self.slack_m, self.reach_slack_m)[0][0] for side in sides):
            return ""
        return f"the tracked point cannot be the {self.hand} hand of the tracked body"

    def inside_surface(self, position_cam: np.ndarray, body=None) -> str:
        """See :meth:`Initializer.inside_surface`: on a tracked body, the position lies nearer
        its shoulder than a hand's centre does (UPPER_ARM_M: the arm, its hand behind the body
        or beyond it), or the body's points in a shell around it (SHELL_M) lie all around it,
        not to one side as a forearm does behind a hand (their mean direction's length below
        END_MIN_RESULTANT)."""
        if not _usable(body):
            return ""
        p = self.mount.to_robot(position_cam)
        _, reach = self._nearest_shoulder(body, p)
        if reach < UPPER_ARM_M:
            return f"the tracked point is {reach:.2f} m from the shoulder: the arm, not its end"
        r = shell_resultant(body.points[body.mask], p)
        if r is None or r >= END_MIN_RESULTANT:
            return ""
        return f"the tracked point is inside a surface, not at the end of an arm (resultant {r:.2f})"

    def _tip(self, frame: Frame, strict: bool) -> np.ndarray:
        """The hand: see the class docstring. ``strict``: only a hand on the ``hand`` side."""
        mask, robot, z = self.person_mask(frame)
        pts = robot[mask]
        chest = self._chest(pts)
        if chest is None:
            if strict:
                raise InitError("the chest is not in view")
            return self._around(pts, pts[int(np.argmin(pts[:, 1]))])
        x, y, h = robot[..., 0], robot[..., 1], robot[..., 2]
        side = x - chest[0]  # the human faces the robot: their right is robot -x
        forward = y < chest[1] - 0.1 - self.forward_m
        # beside the body only below the chest (shoulders stick out sideways too)
        sticks_out = mask & (((np.abs(side) > self.lateral_m) & (h < self.chest_band_m[0])) | forward)
        # an arm is small: a table or a chair joined to the person sticks out more than any arm
        n, labels = cv2.connectedComponents(sticks_out.view(np.uint8), connectivity=8)
        intr = frame.intrinsics
        k = self._k(intr)
        area_m2 = np.bincount(labels.ravel(), weights=(z * z).ravel(), minlength=n) * (k * k / (intr.fx * intr.fy))
        limbs = area_m2 <= self.max_limb_m2
        limbs[0] = False  # the background label
        sticks_out &= limbs[labels]
        on_side = sticks_out & {"right": side < 0, "left": side > 0, "any": True}[self.hand]
        if on_side.sum() * k * k >= 20:
            return self._arm_end(robot[on_side], chest)
        if strict:
            raise InitError(f"no hand sticks out of the torso on the {self.hand} side")
        # the other hand only when it reaches out: one hanging at the side is not handing over
        sticks_out &= forward
        if sticks_out.sum() * k * k < 20:
            raise InitError(f"no hand in view: no {self.hand} arm or reaching arm sticks out of the person's torso")
        arm = robot[sticks_out]
        return self._around(arm, arm[int(np.argmin(arm[:, 1]))])

    def _arm_end(self, arm: np.ndarray, chest: np.ndarray) -> np.ndarray:
        """The end of the arm: its point farthest from the shoulder (a hanging hand is the arm's
        lowest point, a reaching one its nearest to the robot). Depth behind the shoulder does
        not count: that is where flying pixels are."""
        if self.hand == "any":
            sign = 1.0 if np.median(arm[:, 0]) > chest[0] else -1.0
        else:
            sign = -1.0 if self.hand == "right" else 1.0
        d = arm - (chest + np.array([sign * 0.18, -0.1, 0.2]))
        d[:, 1] = np.minimum(d[:, 1], 0.0)
        return self._around(arm, arm[int(np.argmax(np.sum(d**2, axis=1)))])

    def _around(self, pts: np.ndarray, tip: np.ndarray) -> np.ndarray:
        near = pts[np.sum((pts - tip) ** 2, axis=1) < self.tip_radius_m**2]
        return self.mount.to_camera(near.mean(axis=0))


class PixelInitializer(Initializer):
    """A user-given depth pixel (u, v), deprojected with its depth."""

    name = "pixel"

    def __init__(self, u: int, v: int) -> None:
        self.u, self.v = int(u), int(v)

    def detect(self, frame: Frame, body=None) -> np.ndarray:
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

    def detect(self, frame: Frame, body=None) -> np.ndarray:
        return self.inner.detect(frame, body)

    def reanchor(self, frame: Frame, body=None, current=None) -> np.ndarray | None:
        return self.inner.reanchor(frame, body, current)

    def implausible(self, position_cam: np.ndarray, body=None) -> str:
        return self.inner.implausible(position_cam, body)

    def inside_surface(self, position_cam: np.ndarray, body=None) -> str:
        return self.inner.inside_surface(position_cam, body)

    def arm_root(self, body=None) -> np.ndarray | None:
        return self.inner.arm_root(body)

    def cut_by_border(self, position_cam: np.ndarray, region_cam: np.ndarray, body, intr: Intrinsics) -> str:
        return self.inner.cut_by_border(position_cam, region_cam, body, intr)

    def behind_surface(self, position_cam: np.ndarray, behind_cam: np.ndarray, body=None) -> str:
        return self.inner.behind_surface(position_cam, behind_cam, body)

    def begin(self, frame: Frame, body=None) -> InitJob:
        job = InitJob(frame)

        def work():
            try:
                job.finish(position=self.inner.detect(frame, body))
            except InitError as exc:
                job.finish(error=exc)
            except Exception as exc:  # a detector bug must not hang the tracker
                job.finish(error=InitError(f"{self.inner.name} initializer failed: {exc}"))

        threading.Thread(target=work, name="otpviz-init", daemon=True).start()
        return job


#: below a hand's centre, at most its fingers: body points within LEG_RADIUS_M horizontally and
#: LEG_BELOW_M lower, and no nearer the body's axis, are a shin or a thigh continuing down from a
#: knee (a thigh beside a hanging hand lies nearer the axis than the hand)
LEG_RADIUS_M, LEG_BELOW_M, LEG_MIN_POINTS, LEG_INWARD_M = 0.06, (0.12, 0.3), 4, 0.03
#: a hand's surface on the body grid: at least this many points within ``tip_radius_m`` (a far
#: hand covers one or two grid cells; a flying pixel is alone)
TIP_MIN_POINTS = 2
#: the ends of an arm tried, best first, for one that is a hand
TIP_CANDIDATES = 20


#: a hand is the free end of an arm: of the body's points 12 to 20 cm from it (beyond the hand,
#: within a forearm's length), the directions point one way, up the forearm; from the middle of a
#: forearm, a thigh or the torso they point every way. Below END_MIN_RESULTANT, the length of
#: their mean unit direction (1: all one way, 0: evenly all round), the tracked point is taken
#: for no hand. Measured on renders of dev-variation (seed 0): below 0.5 lie 1 % of the tracked
#: frames within 15 cm of the true hand, 40 % of those in view more than 15 cm off and 19 % of
#: those tracked while the hand was hidden.
SHELL_M, SHELL_MIN_POINTS, END_MIN_RESULTANT = (0.12, 0.20), 5, 0.5
#: a hand's centre lies farther from its shoulder than this (dev and dev-variation skeletons:
#: 0.1 % of frames nearer than 0.31 m, none nearer than 0.26 m): a tracked point nearer the
#: body's estimated shoulder is the arm, its hand out of sight. Renders, seeds 0 / 1, after the
#: rise limit: the hand hidden but reported tracked on dev 6.1 / 6.5 -> 6.0 / 6.5 %, on
#: dev-variation 19.8 / 21.1 -> 19.0 / 18.6 %; the hand in view reported hidden +0.1-0.2 points,
#: lost +0.0-0.1; learned end to end on dev-variation +1 motion at the end (0.35 m: 18.1 / 18.0 %,
#: lost +0.3 points on seed 1)
UPPER_ARM_M = 0.30


def shell_resultant(pts: np.ndarray, p: np.ndarray, shell_m: tuple[float, float] = SHELL_M) -> float | None:
    """The length of the mean unit direction from ``p`` to the points (robot frame, m) between
    ``shell_m`` from it: near 1 where they all lie one way, near 0 where they surround it;
    None with fewer than SHELL_MIN_POINTS there."""
    d = np.linalg.norm(pts - p, axis=1)
    near = (d > shell_m[0]) & (d < shell_m[1])
    if near.sum() < SHELL_MIN_POINTS:
        return None
    return float(np.linalg.norm(((pts[near] - p) / d[near, None]).mean(axis=0)))


def _on_leg(pts: np.ndarray, p: np.ndarray, axis: np.ndarray) -> bool:
    """Whether the body (robot-frame points) continues below ``p`` like a leg; ``axis``: a point
    on the body's vertical axis (the chest)."""
    dz = p[2] - pts[:, 2]
    r = np.hypot(pts[:, 0] - axis[0], pts[:, 1] - axis[1])
    r_p = math.hypot(p[0] - axis[0], p[1] - axis[1])
    near = ((dz > LEG_BELOW_M[0]) & (dz < LEG_BELOW_M[1]) & (r > r_p - LEG_INWARD_M)
            & ((pts[:, 0] - p[0]) ** 2 + (pts[:, 1] - p[1]) ** 2 < LEG_RADIUS_M**2))
    return int(near.sum()) >= LEG_MIN_POINTS


#: an arm's end with the image's border this close is a limb cut by the border, not a hand (dev
#: renders, seeds 0 / 1: the last second's p95 10.1 -> 7.3 cm and 11.6 -> 7.7 cm; 6 cm gave 7.9
#: and 8.8, 15 cm the same as 10 cm)
CUT_RADIUS_M = 0.10
#: an arm's end this close to the left no-depth band's edge (px) lies at the band
BAND_MARGIN_PX = 2.0
#: a tracked point at the no-depth band nearer its shoulder than this is a forearm whose hand is
#: in the band (dev skeletons: the hand's centre lies 0.46 m or more from the shoulder in 95 % of
#: frames; the estimated shoulder is off by -5 / +8 cm, 5th / 95th percentile). Dev renders,
#: seeds 0 / 2: the last second's p95 7.4 -> 6.8 cm and 9.5 -> 7.6 cm, visible frames lost
#: +0.1 points; replayed from per-frame figures, 0.4 m won about half as much and 0.6 m cost
#: four to ten times the visible frames
STUMP_REACH_M = 0.5
#: a tracked hand this far in front of the chest (horizontally) reaches out (as the body tracker
#: has it by default), and a re-anchor may not move it down by more than REANCHOR_DROP_M. Dev
#: renders, seed 0: of 1141 re-anchors 538 moved the track nearer the true hand and 199 farther;
#: replayed on them, the rule stops 13 of the 199 (16 of the 25 in the last 0.3 s before the
#: transfer are drops of 0.25 m or more) and none of the 538, at 0.2-0.3 m ahead and drops of
#: 0.25-0.35 m alike. Seed 1, not used to choose it: 11 of 225 and none of 569
REACHING_AHEAD_M = BodyConfig.reach_ahead_m
REANCHOR_DROP_M = 0.25


def _reaching_over(body, hand: np.ndarray, found: np.ndarray) -> bool:
    """Whether ``hand`` (robot frame), tracked out in front of the body, lies well above what a
    re-anchor ``found``: mean shift slides off a reaching hand onto its forearm, never half a metre
    down, while a knee or a thigh cut by the image's bottom edge looks like an arm's end there."""
    return body.ahead_m(hand) > REACHING_AHEAD_M and hand[2] - found[2] > REANCHOR_DROP_M


def _shoulder(body, side: str) -> np.ndarray:
    """The tracked body's shoulder on ``side`` ("right" or "left"), robot frame."""
    return body.right_shoulder if side == "right" else body.left_shoulder


def _at_border(body, intr: Intrinsics) -> np.ndarray:
    """(H/k, W/k) bool: grid cells on the border of what the depth image can show, within a cell:
    its four sides, and on the left the no-depth band at each cell's depth."""
    z = body.depth
    cols = np.arange(z.shape[1], dtype=np.float32) * body.stride
    border = cols[None, :] <= left_band_px(intr, z) + 1.5 * body.stride
    border[:, -2:] = True
    border[:2, :] = True
    border[-2:, :] = True
    return border


def _usable(body) -> bool:
    """Whether a body estimate has what :meth:`DepthInitializer.hand_on_body` needs: a chest
    measured in this frame (a predicted one, for a torso cut by the image edge, is too rough)."""
    return body is not None and body.status is BodyStatus.TRACKED and body.mask is not None and body.heading is not None
