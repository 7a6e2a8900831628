"""Synthetic D435 recordings with ground truth: a capsule body around a BODY_34 skeleton, ray-cast
with open3d's ``RaycastingScene`` from a camera in the robot's chest, a D435-like noise model,
a simple shaded color image, written as a genuine .db3 plus a JSON sidecar.

Frames: the body and the scene live in the robot frame (m); the camera's pose is a
:class:`CameraMount`. Depth is along the camera's optical axis, 1 mm units.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from otpviz.sidecars import DataError, check_transfer_time, read_sidecar
from otpviz.geometry import CameraMount, Intrinsics, ray_table
from otpviz.sources import body as B

DEPTH_SCALE = 0.001


@dataclass(frozen=True)
class NoiseModel:
    """D435-like depth errors. ``sigma(z) = z^2 * subpixel / (f * baseline)`` (m)."""

    subpixel: float = 0.08
    baseline_m: float = 0.05
    edge_jump_m: float = 0.05  # neighbours this far apart in depth make an edge
    edge_hole_prob: float = 0.5  # edge pixels with no depth
    flying_prob: float = 0.3  # edge pixels with a depth between foreground and background
    invalid_band: bool = True  # the left band the left imager sees alone
    max_range_m: float = 6.0  # beyond this the D435 reports no depth

    def sigma_m(self, z_m: np.ndarray, f_px: float) -> np.ndarray:
        return z_m * z_m * self.subpixel / (f_px * self.baseline_m)

    def apply(self, z_m: np.ndarray, f_px: float, rng: np.random.Generator) -> np.ndarray:
        """Noisy copy of a clean depth image (m, 0 = none)."""
        z = z_m.copy()
        valid = z > 0
        z[valid] += rng.normal(0.0, 1.0, int(valid.sum())) * self.sigma_m(z[valid], f_px)
        pad = np.pad(z_m, 1, mode="edge")
        sides = (pad[1:-1, :-2], pad[1:-1, 2:], pad[:-2, 1:-1], pad[2:, 1:-1])
        lo = np.minimum(np.minimum(sides[0], sides[1]), np.minimum(sides[2], sides[3]))
        hi = np.maximum(np.maximum(sides[0], sides[1]), np.maximum(sides[2], sides[3]))
        edge = valid & ((hi - lo) > self.edge_jump_m)
        roll = rng.random(z.shape)
        holes = edge & (roll < self.edge_hole_prob)
        flying = edge & ~holes & (roll < self.edge_hole_prob + self.flying_prob) & (lo > 0)
        z[flying] = lo[flying] + (hi[flying] - lo[flying]) * rng.random(int(flying.sum()))
        z[holes] = 0.0
        if self.invalid_band:
            u = np.arange(z.shape[1])[None, :]
            z[(u < f_px * self.baseline_m / np.maximum(z_m, 1e-3)) & valid] = 0.0
        z[~valid | (z_m > self.max_range_m)] = 0.0
        return np.clip(z, 0.0, None)


# ---------------------------------------------------------------------------------- meshes


def _cylinder_template(n: int = 12):
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.column_stack([np.cos(a), np.sin(a)])
    v = np.vstack([np.column_stack([ring, np.zeros(n)]), np.column_stack([ring, np.ones(n)])])
    i = np.arange(n)
    tri = np.vstack([np.column_stack([i, (i + 1) % n, i + n]), np.column_stack([(i + 1) % n, (i + 1) % n + n, i + n])])
    return v, tri


def _sphere_template(lat: int = 7, lon: int = 12):
    th = np.linspace(0, np.pi, lat + 1)
    ph = np.linspace(0, 2 * np.pi, lon, endpoint=False)
    v = np.array([[np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)] for t in th for p in ph])
    tri = []
    for a in range(lat):
        for b in range(lon):
            p0, p1 = a * lon + b, a * lon + (b + 1) % lon
            q0, q1 = p0 + lon, p1 + lon
            tri += [[p0, q0, p1], [p1, q0, q1]]
    return v, np.array(tri)


CYL_V, CYL_T = _cylinder_template()
SPH_V, SPH_T = _sphere_template()


def _frame_along(d: np.ndarray) -> np.ndarray:
    """3x3 whose third column is the unit vector ``d``."""
    z = d / np.linalg.norm(d)
    x = np.cross(z, [0.0, 0.0, 1.0] if abs(z[2]) < 0.9 else [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


class MeshBuilder:
    """Accumulates triangles with a part label each."""

    def __init__(self) -> None:
        self.v: list[np.ndarray] = []
        self.t: list[np.ndarray] = []
        self.part: list[np.ndarray] = []
        self._n = 0

    def add(self, v: np.ndarray, t: np.ndarray, part: int) -> None:
        self.v.append(v)
        self.t.append(t + self._n)
        self.part.append(np.full(len(t), part, dtype=np.uint8))
        self._n += len(v)

    def sphere(self, c, r: float, part: int) -> None:
        self.add(SPH_V * r + c, SPH_T, part)

    def capsule(self, a, b, r: float, part: int) -> None:
        a, b = np.asarray(a, float), np.asarray(b, float)
        d = b - a
        length = float(np.linalg.norm(d))
        if length > 1e-6:
            v = CYL_V * [r, r, length]
            self.add(v @ _frame_along(d).T + a, CYL_T, part)
        self.sphere(a, r, part)
        self.sphere(b, r, part)

    def box(self, center, size, part: int) -> None:
        c, s = np.asarray(center, float), np.asarray(size, float) / 2
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * s + c
        faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
        tri = np.array([t for a, b, cc, d in faces for t in ((a, b, cc), (a, cc, d))])
        self.add(corners, tri, part)

    def arrays(self):
        return (np.vstack(self.v).astype(np.float32), np.vstack(self.t).astype(np.uint32), np.concatenate(self.part))


def body_mesh(joints: np.ndarray, obj_center: np.ndarray | None = None, obj: str | None = None) -> MeshBuilder:
    m = MeshBuilder()
    for a, b, r, part in B.CAPSULES:
        m.capsule(joints[a], joints[b], r, part)
    for j, r, part in B.SPHERES:
        m.sphere(joints[j], r, part)
    if obj_center is not None and obj:
        if obj == "bottle":
            m.capsule(obj_center - [0, 0, 0.09], obj_center + [0, 0, 0.09], 0.035, B.OBJECT)
        elif obj == "box":
            m.box(obj_center + [0, -0.04, 0.05], (0.2, 0.08, 0.3), B.OBJECT)
        elif obj == "bowl":
            m.capsule(obj_center - [0, 0, 0.02], obj_center + [0, 0, 0.03], 0.12, B.OBJECT)
    return m


# ---------------------------------------------------------------------------------- renderer


#: a hand counts as hidden when the first surface seen at its centre's pixel is not the hand's own
#: (palm and fingers, which reach up to 9.5 cm in front of the centre: the palm sphere's far side)
#: and lies more than this in front of the centre
VISIBLE_TOLERANCE_M = 0.06


def hand_visible(intr: Intrinsics, mount: CameraMount, clean_depth_m: np.ndarray, hand_robot_m: np.ndarray,
                 max_range_m: float, labels: np.ndarray | None = None) -> bool:
    """The ground truth's visibility rule: the true hand centre projects into the depth image,
    within the sensor's range, and the first surface along that pixel's ray is the hand's own
    (``labels``, the render's part per pixel, says ``R_HAND_SKIN``) or lies no more than
    ``VISIBLE_TOLERANCE_M`` in front of it (along the optical axis, noise-free depth). Without
    ``labels`` only the depth test is made, and a hand seen palm first counts as hidden."""
    p = mount.to_camera(hand_robot_m)
    if not 0.0 < p[2] <= max_range_m:
        return False
    u, v = int(round(intr.ppx + intr.fx * p[0] / p[2])), int(round(intr.ppy + intr.fy * p[1] / p[2]))
    if not (0 <= u < intr.width and 0 <= v < intr.height):
        return False
    seen = clean_depth_m[v, u]
    own = labels is not None and labels[v, u] == B.R_HAND_SKIN
    return bool(seen > 0 and (own or seen >= p[2] - VISIBLE_TOLERANCE_M))


def hand_center(joints: np.ndarray) -> np.ndarray:
    """Center of the drawn right hand (palm sphere plus fingers): half-way from the
    BODY_34 hand joint to the hand tip. The ground truth a depth tracker can see."""
    return joints[B.R_HAND] + 0.5 * (joints[B.R_TIP] - joints[B.R_HAND])


class Renderer:
    """Ray-casts a body (rebuilt every frame) and a static room from a chest camera."""

    FLOOR, WALL, TABLE = 10, 11, 12  # after the body's parts (otpviz.sources.body)
    STATIC_COLORS = {10: (120, 120, 115), 11: (200, 190, 170), 12: (140, 100, 60)}

    def __init__(self, intr: Intrinsics, mount: CameraMount, wall_y_m: float = 7.0, table_xy_m=None,
                 threads: int = 0) -> None:
        """``threads``: the ray caster's threads (0: every core); one per task when a batch runs
        on several workers, which would otherwise fight over the cores."""
        import open3d as o3d

        self.o3d = o3d
        self.threads = threads
        self.intr, self.mount = intr, mount
        rays = ray_table(intr).astype(np.float64)
        cam_dirs = np.concatenate([rays, np.ones(rays.shape[:2] + (1,))], axis=-1)
        dirs = cam_dirs @ mount.rotation.T  # robot frame; camera-z component stays 1
        origins = np.broadcast_to(np.asarray(mount.position_m, float), dirs.shape)
        self._rays = np.ascontiguousarray(np.concatenate([origins, dirs], axis=-1).astype(np.float32))
        self._unit_dirs = dirs / np.linalg.norm(dirs, axis=-1, keepdims=True)
        room = MeshBuilder()
        room.box((0.0, 2.5, -0.05), (12.0, 14.0, 0.1), self.FLOOR)
        room.box((0.0, wall_y_m + 0.05, 1.5), (12.0, 0.1, 3.0), self.WALL)
        if table_xy_m is not None:
            room.box((table_xy_m[0], table_xy_m[1], 0.37), (0.6, 0.5, 0.74), self.TABLE)
        self._palette = np.zeros((256, 3))
        self._palette[: len(B.PART_COLORS)] = B.PART_COLORS
        for k, c in self.STATIC_COLORS.items():
            self._palette[k] = c
        # The room does not move: cast it once, and each frame only the rays that can meet the body.
        z, labels, normals = self._cast(room.arrays(), self._rays)
        self._room_color = self._shade(labels, normals, self._unit_dirs)
        self._room_depth = np.where(np.isfinite(z), z, 0.0)
        self._room_labels = labels

    def _cast(self, mesh: tuple[np.ndarray, np.ndarray, np.ndarray], rays: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For ``mesh`` (vertices, triangles, part per triangle): (camera z (m), inf where nothing
        is hit; part label, 255 where nothing; normal) per ray."""
        o3d = self.o3d
        v, t, part = mesh
        scene = o3d.t.geometry.RaycastingScene(nthreads=self.threads)
        scene.add_triangles(o3d.core.Tensor(v), o3d.core.Tensor(t))
        hit = scene.cast_rays(o3d.core.Tensor(rays), nthreads=self.threads)
        z = hit["t_hit"].numpy().astype(np.float64)
        ok = np.isfinite(z)
        labels = np.full(z.shape, 255, dtype=np.uint8)
        labels[ok] = part[hit["primitive_ids"].numpy()[ok]]
        return z, labels, hit["primitive_normals"].numpy()

    def _body_window(self, vertices_m: np.ndarray) -> tuple[slice, slice]:
        """The pixel rows and columns that can see ``vertices_m`` (robot frame): their projected
        bounding box with a pixel to spare, or the whole image when the pinhole cannot say."""
        whole = slice(0, self.intr.height), slice(0, self.intr.width)
        cam = self.mount.to_camera(vertices_m)
        if self.intr.distorted or cam[:, 2].min() < 0.05:
            return whole
        u = self.intr.fx * cam[:, 0] / cam[:, 2] + self.intr.ppx
        v = self.intr.fy * cam[:, 1] / cam[:, 2] + self.intr.ppy
        u0, u1 = max(int(np.floor(u.min())) - 1, 0), min(int(np.ceil(u.max())) + 2, self.intr.width)
        v0, v1 = max(int(np.floor(v.min())) - 1, 0), min(int(np.ceil(v.max())) + 2, self.intr.height)
        return slice(v0, max(v1, v0)), slice(u0, max(u1, u0))

    def _shade(self, labels: np.ndarray, normals: np.ndarray, unit_dirs: np.ndarray) -> np.ndarray:
        """uint8 colour of each hit: its part's colour, darker as the surface turns from the ray."""
        shade = 0.35 + 0.65 * np.abs(np.sum(normals * unit_dirs, axis=-1))
        color = np.clip(self._palette[labels] * shade[..., None], 0, 255).astype(np.uint8)
        color[labels == 255] = 0
        return color

    def render(self, mesh: MeshBuilder) -> tuple[np.ndarray, np.ndarray]:
        """(clean depth (H, W) m, 0 where nothing is hit; color (H, W, 3) uint8) of one frame."""
        return self.render_parts(mesh)[:2]

    def render_parts(self, mesh: MeshBuilder) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`render`, and the part seen at each pixel ((H, W) uint8: a body part of
        otpviz.sources.body, one of the room's, or 255 for nothing)."""
        depth, color, parts = self._room_depth.copy(), self._room_color.copy(), self._room_labels.copy()
        body = mesh.arrays()
        rows, cols = self._body_window(body[0])
        if rows.stop > rows.start and cols.stop > cols.start:
            z, labels, normals = self._cast(body, self._rays[rows, cols])
            room_z = depth[rows, cols]
            near = np.isfinite(z) & ((z < room_z) | (room_z == 0.0))
            depth[rows, cols] = np.where(near, z, room_z)
            color[rows, cols] = np.where(near[..., None], self._shade(labels, normals, self._unit_dirs[rows, cols]),
                                         color[rows, cols])
            parts[rows, cols] = np.where(near, labels, parts[rows, cols])
        return depth, color, parts


# ---------------------------------------------------------------------------------- recordings


@dataclass
class SynthMotion:
    """What to render: joints per frame (robot frame) and what the sidecar says about it."""

    name: str
    t: np.ndarray
    joints: np.ndarray  # (T, 34, 3)
    reference_otp: np.ndarray
    transfer_time: float
    mount: CameraMount
    obj_center: np.ndarray | None = None
    obj: str | None = None
    table_xy_m: tuple[float, float] | None = None
    meta: dict | None = None


def scenario_motion(name: str, fps: float, seed: int) -> SynthMotion:
    if name not in B.SCENARIOS:
        raise DataError(f"unknown scenario {name!r} (known: {', '.join(B.SCENARIOS)})")
    sc = B.vary(B.SCENARIOS[name], np.random.default_rng(seed))
    t, joints, obj = B.scenario_skeletons(sc, fps)
    table = (-0.45 * sc.height_m / B.TEMPLATE_HEIGHT_M - 0.1, sc.stop_y_m) if sc.pregrasp == "table" else None
    k = min(int(np.searchsorted(t, sc.transfer_s - 1e-6)), len(t) - 1)
    return SynthMotion(
        name=name, t=t, joints=joints, reference_otp=hand_center(joints[k]), transfer_time=sc.transfer_s,
        mount=CameraMount(position_m=(0.0, 0.0, 1.1), tilt_deg=5.0), obj_center=obj, obj=sc.obj,
        table_xy_m=table, meta={"scenario": asdict(sc), "seed": seed},
    )


#: a dataset motion is rendered up to this long after its transfer: the end of the reach and the
#: hand drawing back. The receiver then walks on past the robot and out of the camera's view,
#: which neither the predictors nor the scoring look at (dev: the hand is out of view in 74 % of
#: those frames), and which would double the render time.
RENDER_AFTER_TRANSFER_S = 0.5


def dataset_motion(npz_path: Path, fps: float) -> SynthMotion:
    """A dataset skeleton, up to ``RENDER_AFTER_TRANSFER_S`` after its transfer; its JSON sidecar
    (``<name>.json`` beside it) gives the reference."""
    npz_path = Path(npz_path)
    name = npz_path.name.removesuffix("_skeleton.npz")
    sidecar = npz_path.with_name(f"{name}.json")
    if not npz_path.exists():
        raise DataError(f"{npz_path}: no such file")
    if not sidecar.exists():
        raise DataError(f"{npz_path}: no sidecar {sidecar.name} beside it")
    meta = read_sidecar(sidecar)
    try:
        t, human, robot, src_fps = B.dataset_skeleton(npz_path)
    except (OSError, KeyError, ValueError) as exc:
        raise DataError(f"{npz_path}: not a dataset skeleton file ({exc})") from None
    if human.ndim != 3 or human.shape[1:] != (34, 3) or not np.isfinite(human).all():
        raise DataError(f"{npz_path}: 'human' must be finite (T, 34, 3) BODY_34 joints")
    if abs(fps - src_fps) > 1e-6:
        t_new = np.arange(0.0, t[-1] + 1e-9, 1.0 / fps)
        flat = human.reshape(len(t), -1)
        human = np.stack([np.interp(t_new, t, flat[:, k]) for k in range(flat.shape[1])], axis=1).reshape(-1, 34, 3)
        t = t_new
    chest = robot[: min(10, len(robot)), B.CHEST].mean(axis=0)
    check_transfer_time(float(meta["transfer_time"]), float(t[0]), float(t[-1]), sidecar)
    keep = t <= float(meta["transfer_time"]) + RENDER_AFTER_TRANSFER_S + 1e-6
    t, human = t[keep], human[keep]
    # the dataset's reference is the hand joint; the ground truth here is the drawn hand's center
    k = min(int(np.searchsorted(t, float(meta["transfer_time"]) - 1e-6)), len(t) - 1)
    reference = np.asarray(meta["reference_otp"], float) + hand_center(human[k]) - human[k, B.R_HAND]
    return SynthMotion(
        name=name, t=t, joints=human, reference_otp=reference,
        transfer_time=float(meta["transfer_time"]), mount=CameraMount(position_m=tuple(chest), tilt_deg=5.0),
        meta={"source_motion": npz_path.name, "dataset_sidecar": {k: meta[k] for k in ("robot_position", "human_initial_position") if k in meta}},
    )


def write_recording(
    motion: SynthMotion,
    out: Path,
    intr: Intrinsics,
    fps: float,
    seed: int = 0,
    noise: NoiseModel = NoiseModel(),
    on_frame: Callable[[int, int], None] | None = None,
    threads: int = 0,
) -> dict:
    """Render ``motion`` into ``out`` (.db3) and ``out.with_suffix('.json')``; returns the sidecar.
    ``threads``: see :class:`Renderer`."""
    from otpviz.sources.realsense import RecordingWriter

    rng = np.random.default_rng(seed)
    renderer = Renderer(intr, motion.mount, table_xy_m=motion.table_xy_m, threads=threads)
    hand_truth, chest_truth, visible = [], [], []
    with RecordingWriter(out, intr, int(round(fps)), depth_scale=DEPTH_SCALE) as writer:
        for k, t in enumerate(motion.t):
            oc = None if motion.obj_center is None else motion.obj_center[k]
            clean, color, parts = renderer.render_parts(body_mesh(motion.joints[k], oc, motion.obj))
            noisy = noise.apply(clean, intr.fx, rng)
            units = np.clip(np.round(noisy / DEPTH_SCALE), 0, 65535).astype(np.uint16)
            writer.write(units, float(t), k, color)
            hand = hand_center(motion.joints[k])
            hand_truth.append([round(float(t), 6), *(round(float(c), 5) for c in hand)])
            chest_truth.append([round(float(t), 6), *(round(float(c), 5) for c in motion.joints[k, B.CHEST])])
            visible.append(hand_visible(intr, motion.mount, clean, hand, noise.max_range_m, parts))
            if on_frame is not None:
                on_frame(k + 1, len(motion.t))
    chest0 = motion.joints[0, B.CHEST]
    sidecar = {
        "name": motion.name,
        "source": "otpviz synth",
        "fps": fps,
        "n_frames": len(motion.t),
        "resolution": [intr.width, intr.height],
        "robot_position": [round(float(c), 4) for c in motion.mount.position_m],
        "human_initial_position": [round(float(c), 4) for c in chest0],
        "reference_otp": [round(float(c), 4) for c in motion.reference_otp],
        "transfer_time": round(float(motion.transfer_time), 4),
        "transfer_frame": int(np.searchsorted(motion.t, motion.transfer_time - 1e-6)),
        "valid": True,
        "camera": {"position_m": list(motion.mount.position_m), "tilt_deg": motion.mount.tilt_deg, "yaw_deg": motion.mount.yaw_deg},
        "hand": "right",
        "hand_truth": hand_truth,
        "hand_visible": visible,
        "chest_truth": chest_truth,
        "frame": {"name": "robot", "description": "z up, y from the robot towards the human, x = y cross z; m, s"},
        **(motion.meta or {}),
    }
    out.with_suffix(".json").write_text(json.dumps(sidecar, indent=1) + "\n")
    return sidecar


SUITES = ("paper", "dynamic")


def plan_renders(out: Path, fps: float, seed: int, motion: Path | None = None, scenario: str | None = None,
                 suite: str | None = None, dataset: Path | None = None,
                 count: int | None = None) -> list[tuple[Path, Callable[[], SynthMotion]]]:
    """(output .db3, motion maker) for each recording that ``otpviz synth`` renders: one dataset
    skeleton, one scenario, or a suite into the folder ``out``: ``paper`` (the paper's 19
    scenarios) or ``dynamic`` (the valid skeletons of the motion folder ``dataset``, in natural
    order, the first ``count`` of them). Nothing is rendered yet."""
    out = Path(out)
    if suite is None:
        return [(out, (lambda: dataset_motion(motion, fps)) if motion is not None else (lambda: scenario_motion(scenario, fps, seed)))]
    if suite not in SUITES:
        raise DataError(f"unknown suite {suite!r} (known: {', '.join(SUITES)})")
    if out.exists() and not out.is_dir():
        raise DataError(f"{out}: is a file; --suite writes a folder")
    if suite == "paper":
        return [(out / f"paper_{k + 1:02d}_{name}.db3", lambda n=name, k=k: scenario_motion(n, fps, seed * 1000 + k))
                for k, name in enumerate(B.PAPER_SUITE)][:count]
    if dataset is None:
        raise DataError("--suite dynamic needs --dataset DIR, a folder of motions with _skeleton.npz files")
    if not Path(dataset).is_dir():
        raise DataError(f"{dataset}: no such folder (--dataset: a folder of motions with _skeleton.npz files)")
    skeletons = dataset_skeletons(Path(dataset))[:count]
    return [(out / f"{p.name.removesuffix('_skeleton.npz')}.db3", lambda p=p: dataset_motion(p, fps)) for p in skeletons]


def dataset_skeletons(folder: Path) -> list[Path]:
    """The skeleton files of the valid motions in ``folder``, in natural order (_9 before _10)."""
    def key(p: Path):
        head, _, tail = p.name.removesuffix("_skeleton.npz").rpartition("_")
        return (head, int(tail)) if tail.isdigit() else (p.name, -1)

    found = []
    for p in sorted(folder.glob("*_skeleton.npz"), key=key):
        sidecar = p.with_name(p.name.removesuffix("_skeleton.npz") + ".json")
        if sidecar.exists() and read_sidecar(sidecar).get("valid", True):
            found.append(p)
    if not found:
        raise DataError(f"{folder}: no valid motions with <name>_skeleton.npz and <name>.json in this folder")
    return found


def render_recording(
    motion: SynthMotion,
    out: Path,
    intr: Intrinsics,
    fps: float,
    seed: int = 0,
    on_frame: Callable[[int, int], None] | None = None,
    threads: int = 0,
) -> dict:
    """:func:`write_recording` through temporary names, renamed into ``out`` and its sidecar only
    once complete: a failed or interrupted render leaves nothing behind."""
    out = Path(out)
    tmp = out.with_name(f".{out.stem}.partial.db3")
    tmp.unlink(missing_ok=True)
    try:
        sidecar = write_recording(motion, tmp, intr, fps, seed=seed, on_frame=on_frame, threads=threads)
    except BaseException:
        tmp.unlink(missing_ok=True)
        tmp.with_suffix(".json").unlink(missing_ok=True)
        raise
    tmp.replace(out)
    tmp.with_suffix(".json").replace(out.with_suffix(".json"))
    return sidecar


def render_job(job: tuple[Path, Callable[[], SynthMotion]], intr: Intrinsics, fps: float, seed: int,
               threads: int = 0) -> int:
    """One task of a batch render: ``(out, motion maker)`` from :func:`plan_renders` rendered
    into ``out``; returns the frames written."""
    out, make = job
    motion = make()
    render_recording(motion, out, intr, fps, seed=seed, threads=threads)
    return len(motion.t)


def synth_speed(intr: Intrinsics, frames: int = 30) -> float:
    """Rendered and noised frames per second (without writing), for the benchmark."""
    m = scenario_motion("normal", 30.0, 0)
    renderer = Renderer(intr, m.mount)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for k in range(frames):
        clean, _ = renderer.render(body_mesh(m.joints[k * 3]))
        NoiseModel().apply(clean, intr.fx, rng)
    return frames / (time.perf_counter() - t0)
