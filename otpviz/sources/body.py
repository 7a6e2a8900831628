"""Human bodies for synthetic recordings: BODY_34 skeletons (the ZED layout the dataset uses) and
the capsules drawn around them, plus parametric skeletons of the paper's static handover.

All positions in the robot frame (m): z up, y from the robot towards the human; times in s.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from otpviz.prediction.minjerk import minjerk_progress

# BODY_34 joint indices used here
PELVIS, NAVAL, CHEST, NECK = 0, 1, 2, 3
L_CLAV, L_SHOULDER, L_ELBOW, L_WRIST, L_HAND, L_TIP, L_THUMB = 4, 5, 6, 7, 8, 9, 10
R_CLAV, R_SHOULDER, R_ELBOW, R_WRIST, R_HAND, R_TIP, R_THUMB = 11, 12, 13, 14, 15, 16, 17
L_HIP, L_KNEE, L_ANKLE, L_FOOT, R_HIP, R_KNEE, R_ANKLE, R_FOOT = 18, 19, 20, 21, 22, 23, 24, 25
HEAD, NOSE, L_EYE, L_EAR, R_EYE, R_EAR, L_HEEL, R_HEEL = 26, 27, 28, 29, 30, 31, 32, 33

TEMPLATE_HEIGHT_M = 1.75  # the joint offsets below are a 1.75 m person's; others are scaled

#: R_HAND_SKIN: the right hand's palm and fingers, drawn as skin; a part of its own, so that a
#: render can tell the hand's own surface from what lies in front of it
SKIN, SHIRT, PANTS, SHOES, OBJECT, R_HAND_SKIN = 0, 1, 2, 3, 4, 5
PART_COLORS = np.array([[224, 172, 140], [40, 90, 170], [50, 50, 60], [30, 30, 30], [220, 60, 40], [224, 172, 140]],
                       dtype=float)

#: (joint a, joint b, radius m, part): the body drawn as capsules between BODY_34 joints
CAPSULES = [
    (PELVIS, NAVAL, 0.14, SHIRT), (NAVAL, CHEST, 0.15, SHIRT), (CHEST, NECK, 0.12, SHIRT),
    (CHEST, L_SHOULDER, 0.08, SHIRT), (CHEST, R_SHOULDER, 0.08, SHIRT), (NECK, HEAD, 0.05, SKIN),
    (L_SHOULDER, L_ELBOW, 0.045, SHIRT), (L_ELBOW, L_WRIST, 0.035, SKIN), (L_WRIST, L_HAND, 0.03, SKIN),
    (L_HAND, L_TIP, 0.025, SKIN),
    (R_SHOULDER, R_ELBOW, 0.045, SHIRT), (R_ELBOW, R_WRIST, 0.035, SKIN), (R_WRIST, R_HAND, 0.03, SKIN),
    (R_HAND, R_TIP, 0.025, R_HAND_SKIN),
    (PELVIS, L_HIP, 0.1, PANTS), (PELVIS, R_HIP, 0.1, PANTS),
    (L_HIP, L_KNEE, 0.075, PANTS), (L_KNEE, L_ANKLE, 0.055, PANTS), (L_ANKLE, L_FOOT, 0.045, SHOES),
    (R_HIP, R_KNEE, 0.075, PANTS), (R_KNEE, R_ANKLE, 0.055, PANTS), (R_ANKLE, R_FOOT, 0.045, SHOES),
]
#: (joint, radius m, part): spheres on top of the capsules (head, palms)
SPHERES = [(HEAD, 0.1, SKIN), (L_HAND, 0.045, SKIN), (R_HAND, 0.045, R_HAND_SKIN)]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _arm_ik(shoulder: np.ndarray, hand: np.ndarray, l1: float, l2: float, hint: np.ndarray) -> np.ndarray:
    """Elbow of a two-link arm reaching from ``shoulder`` to ``hand``, bent towards ``hint``."""
    d = hand - shoulder
    dist = float(np.linalg.norm(d))
    dist = min(max(dist, abs(l1 - l2) + 1e-3), l1 + l2 - 1e-4)
    axis = _unit(d)
    a = (l1 * l1 - l2 * l2 + dist * dist) / (2 * dist)
    h = np.sqrt(max(l1 * l1 - a * a, 0.0))
    perp = hint - axis * (hint @ axis)
    perp = _unit(perp) if np.linalg.norm(perp) > 1e-6 else _unit(np.cross(axis, [0.0, 0.0, 1.0]) + 1e-9)
    return shoulder + axis * a + perp * h


@dataclass(frozen=True)
class Scenario:
    """A parametric static handover in the paper's setting (robot frame, m, s)."""

    name: str = "normal"
    height_m: float = 1.7
    start_m: tuple[float, float] = (0.0, 2.1)  # (x, y) where the human starts walking
    stop_y_m: float = 1.05  # chest distance from the robot when standing
    walk_speed_mps: float = 1.0
    wait_s: float = 0.5  # standing still before the reach
    reach_s: float = 1.24
    skew: float = 1.0  # time warp of the reach profile (<1 peaks early)
    hold_s: float = 0.6
    otp_m: tuple[float, float, float] | None = None  # None: in front of the human, half-way-ish
    role: str = "receiver"  # or "giver" (holds the object)
    obj: str | None = None  # None, "bottle", "box", "bowl"
    pregrasp: str | None = None  # None, "table", "hand_change", "two_hands"
    posture: str = "normal"  # "close" or "far": resting hands near or away from the body
    wave_s: float = 0.0  # waving the right hand before the reach
    approach: bool = True  # walks up from start_m; False: already standing there

    @property
    def reach_start_s(self) -> float:
        return self.walk_s + self.wait_s + self.wave_s + (0.8 if self.pregrasp in ("table", "hand_change") else 0.0)

    @property
    def walk_s(self) -> float:
        if not self.approach:
            return 0.0
        x0, y0 = self.start_m
        return float(np.hypot(x0, y0 - self.stop_y_m)) / self.walk_speed_mps

    @property
    def transfer_s(self) -> float:
        return self.reach_start_s + self.reach_s

    @property
    def duration_s(self) -> float:
        return self.transfer_s + self.hold_s

    def otp(self) -> np.ndarray:
        if self.otp_m is not None:
            return np.asarray(self.otp_m, dtype=float)
        s = self.height_m / TEMPLATE_HEIGHT_M
        return np.array([-0.12, 0.5 * self.stop_y_m, 1.05 * s])


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in [
        Scenario("normal"),
        Scenario("standing", approach=False, wait_s=0.8),
        Scenario("normal_close", posture="close"),
        Scenario("normal_far", posture="far"),
        Scenario("tall", height_m=1.9),
        Scenario("giver_bottle", role="giver", obj="bottle"),
        Scenario("giver_box", role="giver", obj="box"),
        Scenario("giver_bowl", role="giver", obj="bowl"),
        Scenario("two_hands", role="giver", obj="bottle", pregrasp="two_hands"),
        Scenario("table_pregrasp", role="giver", obj="bottle", pregrasp="table"),
        Scenario("hand_change", role="giver", obj="bottle", pregrasp="hand_change"),
        Scenario("edge_of_view", start_m=(1.6, 2.0)),
        Scenario("edge_of_view_left", start_m=(-1.6, 2.0)),
        Scenario("edge_giver", start_m=(1.6, 2.0), role="giver", obj="bottle"),
        Scenario("wave", wave_s=2.0),
    ]
}

#: The paper's 19 recordings: receivers (5 at 1.7 m with postures, 2 tall), 4 givers with
#: objects, one with both hands, 3 pre-grasps, 3 at the edge of the view, one long with waving.
PAPER_SUITE = [
    "normal", "normal", "normal", "normal_close", "normal_far", "tall", "tall",
    "giver_bottle", "giver_bottle", "giver_bowl", "giver_box",
    "two_hands", "table_pregrasp", "table_pregrasp", "hand_change",
    "edge_giver", "edge_of_view", "edge_of_view_left", "wave",
]


def describe(sc: Scenario) -> str:
    """One line for ``otpviz synth --list-scenarios``."""
    parts = [f"{sc.role}", f"{sc.height_m:.2f} m person", f"starts at x={sc.start_m[0]:+.1f} m, y={sc.start_m[1]:.1f} m"]
    if sc.obj:
        parts.append(f"holding a {sc.obj}")
    if sc.pregrasp:
        parts.append({"table": "takes the object from a table", "hand_change": "passes it left to right",
                      "two_hands": "holds it with both hands"}[sc.pregrasp])
    if not sc.approach:
        parts[2] = f"stands at x={sc.start_m[0]:+.1f} m, y={sc.stop_y_m:.1f} m"
    if sc.posture != "normal":
        parts.append("hands close to the body" if sc.posture == "close" else "hands far from the body")
    if sc.wave_s:
        parts.append(f"waves {sc.wave_s:.0f} s first")
    return ", ".join(parts)


def vary(s: Scenario, rng: np.random.Generator) -> Scenario:
    """Realistic variation of one scenario: reach duration 1.24 +- 0.28 s with an asymmetric
    speed profile, where the human stops, where the hand goes."""
    x0, y0 = s.start_m
    stop = float(rng.uniform(0.95, 1.25))
    k = s.height_m / TEMPLATE_HEIGHT_M
    otp = (float(rng.uniform(-0.2, 0.05)), float(stop * rng.uniform(0.42, 0.58)), float(rng.uniform(0.95, 1.15) * k))
    x0 += float(rng.uniform(-0.15, 0.15))
    return replace(
        s,
        start_m=(x0, y0 + float(rng.uniform(-0.1, 0.2))) if s.approach else (x0, stop),
        stop_y_m=stop,
        walk_speed_mps=float(rng.uniform(0.8, 1.2)),
        wait_s=s.wait_s if not s.approach else float(rng.uniform(0.3, 0.8)),
        reach_s=float(np.clip(rng.normal(1.24, 0.28), 0.7, 2.0)),
        skew=float(rng.uniform(0.8, 1.25)),
        otp_m=otp,
    )


def scenario_skeletons(s: Scenario, fps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(t (T,), joints (T, 34, 3), held object center (T, 3) or None) for a scenario."""
    t = np.arange(0.0, s.duration_s + 1e-9, 1.0 / fps)
    k = s.height_m / TEMPLATE_HEIGHT_M
    x0, y0 = s.start_m
    stop = np.array([x0 if not s.approach else 0.0, s.stop_y_m])
    start = np.array([x0, y0])
    walk = np.clip(t / s.walk_s, 0.0, 1.0) if s.walk_s > 0 else np.ones_like(t)
    xy = start + np.outer(_ease(walk), stop - start)
    walking = (t < s.walk_s).astype(float)
    joints = np.zeros((len(t), 34, 3))
    obj = np.zeros((len(t), 3)) if s.obj else None
    otp = s.otp()
    for i, ti in enumerate(t):
        heading = stop - start if walking[i] else np.array([0.0, -1.0])
        fwd = np.append(_unit(heading) if np.linalg.norm(heading) > 1e-6 else [0.0, -1.0], 0.0)
        right = np.cross(fwd, [0.0, 0.0, 1.0])
        base = np.array([xy[i, 0], xy[i, 1], 0.0])
        phase = 2 * np.pi * 0.9 * ti
        bob = 0.015 * walking[i] * abs(np.sin(phase))
        j = _standing(base, fwd, right, k, bob)
        # legs swing while walking
        for hip, knee, ankle, foot, heel, sign in ((L_HIP, L_KNEE, L_ANKLE, L_FOOT, L_HEEL, 1), (R_HIP, R_KNEE, R_ANKLE, R_FOOT, R_HEEL, -1)):
            swing = 0.25 * k * walking[i] * sign * np.sin(phase)
            for jj, frac in ((knee, 0.5), (ankle, 1.0), (foot, 1.0), (heel, 1.0)):
                j[jj] += fwd * swing * frac
        rest_r = _rest_hand(j, right, fwd, k, s.posture, side=1)
        rest_l = _rest_hand(j, right, fwd, k, s.posture, side=-1)
        swing_arm = 0.12 * k * walking[i] * np.sin(phase)
        hand_l = rest_l - fwd * swing_arm
        hand_r = rest_r + fwd * swing_arm
        tr = s.reach_start_s
        if s.wave_s > 0 and s.walk_s + s.wait_s <= ti < s.walk_s + s.wait_s + s.wave_s:
            hand_r = j[R_SHOULDER] + np.array([0, 0, 0.25 * k]) + fwd * 0.15 + right * 0.15 * np.sin(2 * np.pi * 1.5 * ti)
        if s.pregrasp == "table" and tr - 0.8 <= ti < tr:
            side = j[PELVIS] + right * 0.45 * k + np.array([0, 0, 0.0])
            hand_r = rest_r + (side - rest_r) * np.sin(np.pi * (ti - tr + 0.8) / 0.8)
        if s.pregrasp == "hand_change" and tr - 0.8 <= ti < tr:
            mid = j[PELVIS] + fwd * 0.25 + np.array([0, 0, 0.25 * k])
            w = np.sin(np.pi * (ti - tr + 0.8) / 0.8)
            hand_l, hand_r = rest_l + (mid - rest_l) * w, rest_r + (mid - rest_r) * w
        if ti >= tr:
            p = minjerk_progress(min((ti - tr) / s.reach_s, 1.0) ** s.skew)
            hand_r = rest_r + (otp - rest_r) * p
            if s.pregrasp == "two_hands":
                hand_l = rest_l + (otp - right * 0.1 - rest_l) * p
        _place_arm(j, hand_r, right, fwd, k, side=1)
        _place_arm(j, hand_l, right, fwd, k, side=-1)
        joints[i] = j
        if obj is not None:
            holder = j[R_HAND]
            if s.pregrasp == "table" and ti < tr - 0.4:
                holder = j[PELVIS] + right * 0.45 * k
            elif s.pregrasp == "hand_change" and ti < tr - 0.4:
                holder = j[L_HAND]
            obj[i] = holder + fwd * 0.05
    return t, joints, obj


def _ease(s: np.ndarray) -> np.ndarray:
    """Walking progress in [0, 1]: near-constant speed, slower at the start and the stop."""
    s = np.clip(s, 0.0, 1.0)
    return s - 0.3 * np.sin(2 * np.pi * s) / (2 * np.pi)


def _standing(base, fwd, right, k, bob) -> np.ndarray:
    up = np.array([0.0, 0.0, 1.0])
    j = np.zeros((34, 3))
    c = base + up * bob

    def at(z, r=0.0, f=0.0):
        return c + up * z * k + right * r * k + fwd * f * k

    j[PELVIS], j[NAVAL], j[CHEST], j[NECK] = at(0.92), at(1.09), at(1.25), at(1.42)
    j[HEAD], j[NOSE] = at(1.6), at(1.62, 0, 0.1)
    j[L_EYE], j[R_EYE], j[L_EAR], j[R_EAR] = at(1.65, -0.03, 0.08), at(1.65, 0.03, 0.08), at(1.63, -0.07), at(1.63, 0.07)
    j[L_CLAV], j[R_CLAV] = at(1.42, -0.04), at(1.42, 0.04)
    j[L_SHOULDER], j[R_SHOULDER] = at(1.41, -0.18), at(1.41, 0.18)
    j[L_HIP], j[R_HIP] = at(0.92, -0.09), at(0.92, 0.09)
    j[L_KNEE], j[R_KNEE] = at(0.52, -0.1, 0.02), at(0.52, 0.1, 0.02)
    j[L_ANKLE], j[R_ANKLE] = at(0.09, -0.1), at(0.09, 0.1)
    j[L_FOOT], j[R_FOOT] = at(0.03, -0.11, 0.13), at(0.03, 0.11, 0.13)
    j[L_HEEL], j[R_HEEL] = at(0.05, -0.1, -0.05), at(0.05, 0.1, -0.05)
    return j


def _rest_hand(j, right, fwd, k, posture, side) -> np.ndarray:
    out = {"close": 0.02, "normal": 0.08, "far": 0.25}[posture]
    return j[PELVIS] + right * side * (0.2 * k) + fwd * out * k + np.array([0.0, 0.0, -0.02 * k])


def _place_arm(j, hand, right, fwd, k, side) -> None:
    sh, el, wr, ha, tip, th = (
        (R_SHOULDER, R_ELBOW, R_WRIST, R_HAND, R_TIP, R_THUMB) if side > 0 else (L_SHOULDER, L_ELBOW, L_WRIST, L_HAND, L_TIP, L_THUMB)
    )
    shoulder = j[sh]
    hint = right * side * 0.6 - fwd * 0.3 + np.array([0.0, 0.0, -1.0])
    elbow = _arm_ik(shoulder, hand, 0.28 * k, 0.30 * k, hint)
    along = _unit(hand - elbow)
    j[el], j[wr], j[ha] = elbow, hand - along * 0.05 * k, hand
    j[tip] = hand + along * 0.1 * k
    j[th] = hand + along * 0.04 * k - right * side * 0.03


def dataset_skeleton(npz_path) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(t, human joints (T, 34, 3), robot proxy joints (T, 34, 3), fps) of a dataset motion."""
    data = np.load(npz_path)
    fps = float(data["fps"])
    human = np.asarray(data["human"], dtype=float)
    return np.arange(len(human)) / fps, human, np.asarray(data["robot_proxy"], dtype=float), fps
