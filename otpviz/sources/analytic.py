"""Analytic depth scenes: spheres (capsules as chains of spheres) in front of a wall, ray-cast
exactly with numpy through a pinhole. Ground truth for tracker tests and benchmarks.

Everything in the camera frame (m): x right, y down, z forward.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from otpviz.geometry import Intrinsics, ray_table
from otpviz.types import Frame

DEPTH_SCALE = 0.001  # 1 mm per unit, the D435 default


@dataclass
class Scene:
    spheres: list[tuple[np.ndarray, float]] = field(default_factory=list)
    wall_z_m: float | None = 4.0

    def add_sphere(self, center, radius_m: float) -> Scene:
        self.spheres.append((np.asarray(center, dtype=float), float(radius_m)))
        return self

    def add_capsule(self, a, b, radius_m: float) -> Scene:
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / (radius_m / 4))) + 1)
        for s in np.linspace(0.0, 1.0, n):
            self.add_sphere(a + s * (b - a), radius_m)
        return self

    def render(self, intr: Intrinsics) -> np.ndarray:
        """(H, W) float64 depth in meters along the optical axis, 0 where nothing is hit."""
        rays = ray_table(intr).astype(np.float64)
        depth = np.full((intr.height, intr.width), np.inf)
        if self.wall_z_m is not None:
            depth[:] = self.wall_z_m
        for c, r in self.spheres:
            if c[2] - r <= 0.05:
                continue
            # bounding box of the sphere's image (a generous pinhole estimate)
            grow = 1.3 * r / (c[2] - r)
            u0 = int(np.floor(intr.ppx + intr.fx * (c[0] / c[2] - grow))) - 2
            u1 = int(np.ceil(intr.ppx + intr.fx * (c[0] / c[2] + grow))) + 3
            v0 = int(np.floor(intr.ppy + intr.fy * (c[1] / c[2] - grow))) - 2
            v1 = int(np.ceil(intr.ppy + intr.fy * (c[1] / c[2] + grow))) + 3
            u0, v0 = max(u0, 0), max(v0, 0)
            u1, v1 = min(u1, intr.width), min(v1, intr.height)
            if u0 >= u1 or v0 >= v1:
                continue
            d = np.concatenate([rays[v0:v1, u0:u1], np.ones((v1 - v0, u1 - u0, 1))], axis=-1)
            a = np.sum(d * d, axis=-1)
            b = -2.0 * (d @ c)
            cc = c @ c - r * r
            disc = b * b - 4 * a * cc
            hit = disc >= 0
            t = np.where(hit, (-b - np.sqrt(np.where(hit, disc, 0.0))) / (2 * a), np.inf)
            window = depth[v0:v1, u0:u1]
            np.minimum(window, t, out=window)
        depth[~np.isfinite(depth)] = 0.0
        return depth


def person_scene(hand_m, shoulder_m=(0.2, -0.05, 1.6), torso_m=(0.0, 0.0, 1.7), hand_radius_m=0.045) -> Scene:
    """A person facing the camera: torso, head, one arm reaching to a hand sphere at ``hand_m``."""
    torso = np.asarray(torso_m, dtype=float)
    scene = Scene()
    scene.add_capsule(torso + [0, -0.25, 0], torso + [0, 0.35, 0], 0.17)
    scene.add_sphere(torso + [0, -0.55, 0], 0.11)
    shoulder, hand = np.asarray(shoulder_m, dtype=float), np.asarray(hand_m, dtype=float)
    elbow = 0.5 * (shoulder + hand) + [0.05, 0.1, 0.05]
    wrist = hand + (elbow - hand) / np.linalg.norm(elbow - hand) * (hand_radius_m + 0.02)
    scene.add_capsule(shoulder, elbow, 0.045)
    scene.add_capsule(elbow, wrist, 0.028)
    scene.add_sphere(hand, hand_radius_m)
    return scene


def depth_frame(depth_m: np.ndarray, intr: Intrinsics, t: float, number: int) -> Frame:
    """Wrap a metric depth image as a D435-like uint16 frame (1 mm units)."""
    units = np.clip(np.round(depth_m / DEPTH_SCALE), 0, 65535).astype(np.uint16)
    return Frame(depth=units, depth_scale=DEPTH_SCALE, intrinsics=intr, timestamp_s=t, frame_number=number,
                 arrival_s=time.perf_counter())
