"""The paper's hand tracker (Sect. 2.1, after Chen et al.) on organized depth images.

Per frame, from the previous hand position x_prev (camera frame, m):
seed = the point closest to x_prev; hand region = points within ``region_radius_m`` of the seed;
boundary = the region's edge; x_approx = the region point with the most boundary points within
``d_ms_m``; x_hand = mean of the region points within ``d_ms_m`` of x_approx (Eq. 1). One
addition: x_approx also favours points far from where the region's sphere cuts the arm
(``extremity_weight``), because the paper's hand is the end of the arm.

The fast path works in a pixel window around the projection of x_prev and never builds the
full cloud: crop (every s-th pixel of a close hand's window, ``max_region_span_px``), deproject the
window, sphere mask, boundary by erosion of the mask, boundary counts by a box filter in the image,
mean shift in 3D. :func:`locate_hand_reference` does the same on the full cloud with open3d's
boundary points: slow, for checking the fast path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from otpviz.geometry import Intrinsics, project, ray_planes, ray_table


@dataclass(frozen=True)
class TrackerConfig:
    """Tracker parameters; lengths in meters, speeds in m/s."""

    region_radius_m: float = 0.15  # hand region around the seed
    d_ms_m: float = 0.06  # mean-shift / boundary-count radius
    search_radius_m: float = 0.25  # the seed must lie this close to where the hand is expected
    min_depth_m: float = 0.2
    max_depth_m: float = 6.0
    min_region_points: int = 20
    #: region area over the sphere's cross-section above this: the seed sits on the torso or a
    #: wall, not on a hand at the end of an arm
    max_region_fill: float = 0.8
    max_speed_mps: float = 6.0  # faster than a human hand: a jump, not a motion
    #: region edge points this close to the region's sphere are where the sphere cuts the arm,
    #: not the hand's contour: they are not boundary points
    cut_margin_m: float = 0.02
    #: x_approx is sought among region points this close to the seed: the hand is where it was
    #: predicted to be, not wherever the region's edge is busiest (arm against torso)
    approx_search_m: float = 0.08
    #: x_approx scores its boundary count (as a fraction of the best candidate's) plus this
    #: times its distance from where the sphere cuts the arm (in region radii): a hand is the
    #: end of its arm, while boundary counts alone tie along a forearm's two parallel edges
    extremity_weight: float = 0.4
    #: with the arm's shoulder known (a walking person's body track), plus this times the
    #: candidate's distance from it (in region radii): a hanging hand's region holds the forearm,
    #: whose edges score as well as the hand's, and mean shift slides up it (dev renders: the last
    #: 1.0 s p95 from 21 to 11 cm, the pooled median on the paper's suite 1.2 to 1.3 cm)
    shoulder_weight: float = 0.2
    #: the visible surface lies in front of the hand's center; move x_hand this far along the ray
    surface_to_center_m: float = 0.025
    #: with the person's torso leaving the view, a hand this close to the image's edge (pixels)
    #: is taken for gone
    edge_margin_px: int = 8
    #: the region's window is worked on every s-th pixel, s the smallest step at which the
    #: region's sphere spans at most this many pixels: a hand at 0.5 m from a 640x480 camera
    #: covers 50 000 pixels, and 5 000 locate it as well (0 = every pixel). Dev renders, seeds
    #: 0-3 at 424x240 and 60 motions at 640x480: every tracking figure within 0.1 points or
    #: 0.15 cm of every pixel's; locate_hand at 640x480 0.53 -> 0.38 ms median, 0.70 -> 0.38 mean
    max_region_span_px: int = 96

    def __post_init__(self) -> None:
        checks = {
            "region_radius_m": 0.02 <= self.region_radius_m <= 1.0,
            "d_ms_m": 0.005 <= self.d_ms_m <= self.region_radius_m,
            "search_radius_m": 0.01 <= self.search_radius_m <= 2.0,
            "min_depth_m": 0.0 < self.min_depth_m < self.max_depth_m <= 20.0,
            "min_region_points": 1 <= self.min_region_points <= 100000,
            "max_region_fill": 0.0 < self.max_region_fill <= 1.0,
            "max_speed_mps": 0.1 <= self.max_speed_mps <= 100.0,
            "surface_to_center_m": 0.0 <= self.surface_to_center_m <= 0.2,
            "cut_margin_m": 0.0 <= self.cut_margin_m < self.region_radius_m,
            "approx_search_m": 0.0 < self.approx_search_m <= self.region_radius_m,
            "extremity_weight": 0.0 <= self.extremity_weight <= 10.0,
            "shoulder_weight": 0.0 <= self.shoulder_weight <= 10.0,
            "edge_margin_px": 0 <= self.edge_margin_px <= 1000,
            "max_region_span_px": self.max_region_span_px == 0 or 16 <= self.max_region_span_px <= 10000,
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ValueError(f"tracker config: absurd value for {', '.join(bad)}")


@dataclass
class HandEstimate:
    """One tracking step's result and intermediates, camera frame (m)."""

    position: np.ndarray
    seed: np.ndarray
    approx: np.ndarray
    region: np.ndarray  # (K, 3)
    boundary: np.ndarray  # (M, 3)
    #: region points on the image's edge (or at the no-depth band at its left): where the surface
    #: runs on out of view; (0, 3) when the region lies wholly in view
    at_edge: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    #: where the region's sphere cuts the arm (the cut's mean point), or None when nothing runs on
    cut_center: np.ndarray | None = None
    #: region points next to a surface more than OCCLUDER_M nearer the camera, not where the sphere
    #: cuts the arm: where the surface runs on behind something in front of it; (0, 3) when none
    behind: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))


class TrackingFailure(Exception):
    """No plausible hand in this frame; the message says why."""


def depth_to_meters(depth: np.ndarray, depth_scale: float) -> np.ndarray:
    """uint16 depth units or float meters to float32 meters, 0 where there is no data."""
    if depth.dtype == np.uint16:
        z = depth.astype(np.float32)
        z *= np.float32(depth_scale)
        return z
    z = depth.astype(np.float32, copy=True)
    z[~np.isfinite(z)] = 0.0
    return z


def check_depth(depth: np.ndarray, intr: Intrinsics) -> None:
    """Raise ValueError unless ``depth`` is an (H, W) uint16 or float image matching ``intr``."""
    if not isinstance(depth, np.ndarray) or depth.ndim != 2:
        raise ValueError(f"depth must be a 2-D array, got shape {getattr(depth, 'shape', None)}")
    if depth.shape != (intr.height, intr.width):
        raise ValueError(f"depth is {depth.shape[1]}x{depth.shape[0]}, intrinsics say {intr.width}x{intr.height}")
    if depth.dtype != np.uint16 and depth.dtype.kind != "f":
        raise ValueError(f"depth must be uint16 (units) or float (m), got {depth.dtype}")


_KERNEL3 = np.ones((3, 3), np.uint8)


def _mean_shift(cfg: TrackerConfig, xs: np.ndarray, ys: np.ndarray, zs: np.ndarray, approx: np.ndarray) -> np.ndarray:
    """Eq. 1 on the region's point coordinates (three (K,) arrays: separate contiguous arrays
    are 3x faster than a (K, 3) one here), plus the surface-to-center correction along the
    viewing ray. ``approx`` is a region point, so the mean is never of nothing."""
    near = np.flatnonzero((xs - approx[0]) ** 2 + (ys - approx[1]) ** 2 + (zs - approx[2]) ** 2 < cfg.d_ms_m**2)
    hand = np.array([float(c.take(near).sum()) for c in (xs, ys, zs)]) / len(near)
    return hand + cfg.surface_to_center_m * hand / np.linalg.norm(hand)


def _window(intr: Intrinsics, u: float, v: float, radius_m: float, z_m: float):
    """Pixel bounds (u0, u1, v0, v1) of a sphere of ``radius_m`` at depth ``z_m`` around (u, v)."""
    half = int(math.ceil(max(intr.fx, intr.fy) * radius_m / z_m)) + 1
    u, v = int(round(u)), int(round(v))
    return max(u - half, 0), min(u + half + 1, intr.width), max(v - half, 0), min(v + half + 1, intr.height)


def _deproject_window(depth, depth_scale, rays, cfg, bounds, step=1):
    """X, Y, Z (m) and validity of every ``step``-th pixel in ``bounds``; ``rays`` from
    :func:`ray_planes`."""
    u0, u1, v0, v1 = bounds
    z = depth_to_meters(depth[v0:v1:step, u0:u1:step], depth_scale)
    valid = (z > cfg.min_depth_m) & (z < cfg.max_depth_m)
    return rays[0, v0:v1:step, u0:u1:step] * z, rays[1, v0:v1:step, u0:u1:step] * z, z, valid


def region_step(intr: Intrinsics, cfg: TrackerConfig, z_m: float) -> int:
    """The pixel step of the region's window for a seed at depth ``z_m`` (m)."""
    if cfg.max_region_span_px == 0:
        return 1
    span_px = 2.0 * max(intr.fx, intr.fy) * cfg.region_radius_m / z_m
    return max(1, math.ceil(span_px / cfg.max_region_span_px))


def _dist2(X: np.ndarray, Y: np.ndarray, Z: np.ndarray, p) -> np.ndarray:
    """Squared distance (m²) of each pixel's point (X, Y, Z planes) from ``p`` (float32s)."""
    d2 = X - p[0]
    d2 *= d2
    for plane, c in ((Y, p[1]), (Z, p[2])):
        t = plane - c
        t *= t
        d2 += t
    return d2


def locate_hand(
    depth: np.ndarray, depth_scale: float, intr: Intrinsics, prev_m: np.ndarray, cfg: TrackerConfig,
    shoulder_m: np.ndarray | None = None,
) -> HandEstimate:
    """Fast path: one tracking step in a window around the projection of ``prev_m``.
    ``shoulder_m`` (camera frame), the arm's root where a body tracker knows it: x_approx then
    also favours points far from it (``shoulder_weight``)."""
    uv = project(intr, prev_m)
    if uv is None:
        raise TrackingFailure("previous hand position is behind the camera")
    z_prev = max(float(prev_m[2]), cfg.min_depth_m)
    search = _window(intr, uv[0], uv[1], cfg.search_radius_m, z_prev)
    if search[0] >= search[1] or search[2] >= search[3]:
        raise TrackingFailure("previous hand position projects outside the image")

    # 1. seed: the point closest to x_prev, searched on every other pixel of the search window
    #    and refined in the region window (the closest point moves by at most a pixel or two).
    #    Near x_prev first: a point found within NEAR_FOUND_M there has nothing nearer outside
    #    that window, and the whole search window costs ten times as much
    rays = ray_planes(intr)
    prev32 = np.asarray(prev_m, np.float32)
    seed = _coarse_closest(depth, depth_scale, rays, cfg, _window(intr, uv[0], uv[1], NEAR_SEARCH_M, z_prev), prev32)
    if seed is None or seed[0] > NEAR_FOUND_M**2:
        seed = _coarse_closest(depth, depth_scale, rays, cfg, search, prev32)
        if seed is None:
            raise TrackingFailure("no depth data near the previous hand position")
    d2_seed, us, vs, z_seed = seed
    if d2_seed > cfg.search_radius_m**2:
        raise TrackingFailure(f"no point within {cfg.search_radius_m:.2f} m of the previous hand position")

    # 2. the region window: just big enough for the region's sphere around the seed
    bounds = _window(intr, us, vs, cfg.region_radius_m, z_seed)
    step = region_step(intr, cfg, z_seed)
    X, Y, z, valid = _deproject_window(depth, depth_scale, rays, cfg, bounds, step)
    d2 = _dist2(X, Y, z, prev32)
    d2[~valid] = np.inf
    k = _closest_on_surface(d2, z, valid)
    sx, sy, sz = X.flat[k], Y.flat[k], z.flat[k]

    ds2 = _dist2(X, Y, z, (sx, sy, sz))
    region = valid & (ds2 < cfg.region_radius_m**2)
    zr = z[region]
    if len(zr) * step**2 < cfg.min_region_points:
        raise TrackingFailure(f"hand region has only {len(zr) * step**2} points")
    fill = float(zr @ zr) * step**2 / (intr.fx * intr.fy) / (math.pi * cfg.region_radius_m**2)
    if fill > cfg.max_region_fill:
        raise TrackingFailure(f"hand region fills {fill:.0%} of its sphere: a flat surface, not a hand")

    # 3. boundary: the region mask's edge, minus where the sphere cuts the arm
    edge = region & (cv2.erode(region.view(np.uint8), _KERNEL3) == 0)
    boundary = edge & (ds2 < (cfg.region_radius_m - cfg.cut_margin_m) ** 2)
    # the cut: region pixels next to the same surface continuing outside the sphere (a
    # neighbour at a similar depth, unlike the background behind a silhouette)
    beyond = valid & ~region & (np.abs(z - sz) < cfg.region_radius_m + cfg.cut_margin_m)
    cut = region & (cv2.dilate(beyond.view(np.uint8), _KERNEL3) > 0)
    # 4. x_approx: most boundary pixels within d_ms (a box of that size in the image), and far
    #    from the cut
    r_px = max(1, int(round(intr.fx * cfg.d_ms_m / (float(sz) * step))))
    counts = cv2.boxFilter(boundary.view(np.uint8), cv2.CV_32F, (2 * r_px + 1, 2 * r_px + 1), normalize=False)
    candidates = np.flatnonzero(region & (ds2 < cfg.approx_search_m**2))  # the seed is one
    score = counts.ravel()[candidates]
    cuts = np.flatnonzero(cut)
    if cfg.extremity_weight > 0 and len(cuts):
        # (a hand-rolled mean: np.mean on these small index sets costs more than the rest)
        from_cut2 = sum((c.take(candidates) - c.take(cuts).sum() / len(cuts)) ** 2 for c in (X.ravel(), Y.ravel(), z.ravel()))
        score = score / max(float(score.max()), 1.0) + (cfg.extremity_weight / cfg.region_radius_m) * np.sqrt(from_cut2)
    if shoulder_m is not None and cfg.shoulder_weight > 0:
        from_sh2 = sum((c.take(candidates) - float(s)) ** 2 for c, s in zip((X.ravel(), Y.ravel(), z.ravel()), shoulder_m))
        score = score + (cfg.shoulder_weight / cfg.region_radius_m) * np.sqrt(from_sh2)
    a = int(candidates[np.argmax(score)])
    approx = np.array([X.flat[a], Y.flat[a], z.flat[a]], dtype=np.float32)
    xr, yr = X[region], Y[region]
    edge = region & _image_edge(intr, bounds, step, z)
    front = np.where(valid & ~region, z, np.float32(np.inf))
    behind = region & ~cut & (cv2.erode(front, _KERNEL3) < z - OCCLUDER_M)
    # 5. mean shift (Eq. 1), in 3D
    return HandEstimate(
        position=_mean_shift(cfg, xr, yr, zr, approx),
        seed=np.array([sx, sy, sz], dtype=np.float64),
        approx=approx.astype(np.float64),
        region=np.column_stack([xr, yr, zr]),
        boundary=np.column_stack([X[boundary], Y[boundary], z[boundary]]),
        at_edge=np.column_stack([X[edge], Y[edge], z[edge]]),
        cut_center=np.array([float(c[cut].mean()) for c in (X, Y, z)]) if cut.any() else None,
        behind=np.column_stack([X[behind], Y[behind], z[behind]]),
    )


def _image_edge(intr: Intrinsics, bounds, step: int, z: np.ndarray) -> np.ndarray:
    """Which pixels of a window (``bounds``, every ``step``-th pixel, depth ``z`` in m) lie on the
    image's edge, or within the D435's no-depth band at its left (as wide as the stereo baseline
    seen at that depth) and the pixel next to it."""
    u0, u1, v0, v1 = bounds
    us = np.arange(u0, u1, step)[None, :]
    vs = np.arange(v0, v1, step)[:, None]
    return (us < left_band_px(intr, z) + step) | (us >= intr.width - step) | (vs < step) | (vs >= intr.height - step)


#: the D435's stereo baseline (m): the left fx * baseline / z pixels of its depth image are seen
#: by the left imager alone and hold no depth, so what the image's left border cuts ends there
STEREO_BASELINE_M = 0.05


def left_band_px(intr: Intrinsics, z_m):
    """The width (px) of the no-depth band at the depth image's left for surfaces at camera depth
    ``z_m`` (m, a scalar or an array; nearer than 0.1 m counts as 0.1 m)."""
    return intr.fx * STEREO_BASELINE_M / np.maximum(z_m, 0.1)


#: the seed is searched within this of x_prev first (m), and taken from there when it lies within
#: NEAR_FOUND_M: a point that near projects inside that window from 0.3 m on, even at the image's edge
NEAR_SEARCH_M, NEAR_FOUND_M = 0.10, 0.04
#: a pixel outside the hand region this much nearer the camera than a region pixel next to it is
#: something in front of the region's surface (m): the hand's own relief is within its sphere
OCCLUDER_M = 0.05


def _coarse_closest(depth, depth_scale, rays, cfg, bounds, p32):
    """(squared distance, u, v, depth) of the surface point closest to ``p32`` on every other
    pixel of the window ``bounds`` (full-resolution pixels), or None with no depth there."""
    coarse = _halve(bounds)
    if coarse[0] >= coarse[1] or coarse[2] >= coarse[3]:
        return None
    X, Y, z, valid = _deproject_window(depth[::2, ::2], depth_scale, rays[:, ::2, ::2], cfg, coarse)
    if not valid.any():
        return None
    d2 = _dist2(X, Y, z, p32)
    d2[~valid] = np.inf
    k = _closest_on_surface(d2, z, valid)
    ks, kt = divmod(k, X.shape[1])
    return float(d2.flat[k]), 2 * (coarse[0] + kt), 2 * (coarse[2] + ks), float(z.flat[k])


def _closest_on_surface(d2: np.ndarray, z: np.ndarray, valid: np.ndarray, tries: int = 8) -> int:
    """The flat index of the smallest ``d2`` whose pixel has a 4-neighbour at about its depth:
    part of a surface. A flying pixel at a silhouette (a depth somewhere between the hand and the
    wall behind it) has none, and as the seed it would give a hand region of one point. The
    tolerance grows with the stereo noise, about z^2. ``d2`` is changed (rejected pixels set to
    inf); after ``tries`` rejections the next smallest is taken as it is."""
    h, w = z.shape
    for _ in range(tries):
        k = int(np.argmin(d2))
        if not np.isfinite(d2.flat[k]):
            return k
        v, u = divmod(k, w)
        zk = float(z[v, u])
        tol = 0.02 + 0.03 * zk * zk
        for dv, du in ((0, 1), (0, -1), (1, 0), (-1, 0)):
            vv, uu = v + dv, u + du
            if 0 <= vv < h and 0 <= uu < w and valid[vv, uu] and abs(float(z[vv, uu]) - zk) < tol:
                return k
        d2.flat[k] = np.inf
    return int(np.argmin(d2))


def _halve(bounds):
    """Bounds in the image subsampled by 2 (pixel (u, v) there is (2u, 2v) here)."""
    u0, u1, v0, v1 = bounds
    return (u0 + 1) // 2, (u1 + 1) // 2, (v0 + 1) // 2, (v1 + 1) // 2


def full_cloud(depth: np.ndarray, depth_scale: float, intr: Intrinsics, cfg: TrackerConfig) -> np.ndarray:
    """(N, 3) camera-frame points of every valid pixel."""
    z = depth_to_meters(depth, depth_scale)
    valid = (z > cfg.min_depth_m) & (z < cfg.max_depth_m)
    rays = ray_table(intr)[valid]
    zv = z[valid]
    return np.column_stack([rays * zv[:, None], zv])


def locate_hand_reference(
    depth: np.ndarray, depth_scale: float, intr: Intrinsics, prev_m: np.ndarray, cfg: TrackerConfig
) -> HandEstimate:
    """Reference path on the full cloud: open3d boundary points (with normals), exact 3D
    boundary counts. Same algorithm as :func:`locate_hand`, none of its shortcuts."""
    import open3d as o3d

    cloud = full_cloud(depth, depth_scale, intr, cfg)
    if len(cloud) == 0:
        raise TrackingFailure("no depth data")
    d2 = np.sum((cloud - prev_m) ** 2, axis=1)
    k = int(np.argmin(d2))
    if d2[k] > cfg.search_radius_m**2:
        raise TrackingFailure(f"no point within {cfg.search_radius_m:.2f} m of the previous hand position")
    seed = cloud[k]
    ds2 = np.sum((cloud - seed) ** 2, axis=1)
    region = cloud[ds2 < cfg.region_radius_m**2]
    if len(region) < cfg.min_region_points:
        raise TrackingFailure(f"hand region has only {len(region)} points")
    # open3d's boundary test looks for angular gaps among neighbours; on a depth cloud the
    # sampling is anisotropic (a forearm pointing at the camera is sampled sparsely along its
    # length) and flags such surfaces whole, so even the density out first
    pcd = o3d.t.geometry.PointCloud(o3d.core.Tensor(region.astype(np.float32))).voxel_down_sample(0.01)
    pcd.estimate_normals(max_nn=30, radius=0.025)
    _, is_boundary = pcd.compute_boundary_points(radius=0.025, max_nn=30)
    boundary = pcd.point.positions.numpy().astype(np.float64)[is_boundary.numpy().astype(bool)]
    boundary = boundary[np.sum((boundary - seed) ** 2, axis=1) < (cfg.region_radius_m - cfg.cut_margin_m) ** 2]
    # the cut: where the surface leaves the sphere (the cloud in a thin shell outside it)
    cut = cloud[(ds2 >= cfg.region_radius_m**2) & (ds2 < (cfg.region_radius_m + cfg.cut_margin_m) ** 2)]
    if len(boundary) == 0:
        raise TrackingFailure("hand region has no boundary")
    candidates = region[np.sum((region - seed) ** 2, axis=1) < cfg.approx_search_m**2]
    counts = np.zeros(len(candidates), dtype=np.float64)
    for chunk in np.array_split(np.arange(len(candidates)), max(1, len(candidates) // 2048)):
        dd = np.sum((candidates[chunk, None, :] - boundary[None, :, :]) ** 2, axis=-1)
        counts[chunk] = np.sum(dd < cfg.d_ms_m**2, axis=1)
    if cfg.extremity_weight > 0 and len(cut):
        from_cut = np.linalg.norm(candidates - cut.mean(axis=0), axis=1)
        counts = counts / max(counts.max(), 1.0) + (cfg.extremity_weight / cfg.region_radius_m) * from_cut
    approx = candidates[int(np.argmax(counts))]
    return HandEstimate(
        position=_mean_shift(cfg, *region.T.copy(), approx),
        seed=seed,
        approx=approx,
        region=region,
        boundary=boundary,
    )
