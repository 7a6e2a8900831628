"""The body tracker and the hand on the body, on rendered BODY_34 people (open3d ray casting
with the D435 noise model): a hanging hand beside the hip, an arm pointing at the camera, a body
in profile, a person walking in from the edge of the view; and the walker/stander decision."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from otpviz.geometry import CameraMount, Intrinsics, deproject_pixel, project, ray_table
from otpviz.sources import body as B
from otpviz.sources.synthetic import DEPTH_SCALE, NoiseModel, Renderer, body_mesh, hand_center, hand_visible
from otpviz.tracking.body import BodyEstimate, BodyStatus, BodyTracker, block_min_depth, grid_blobs
from otpviz.tracking.hand import STEREO_BASELINE_M
from otpviz.tracking.init import STUMP_REACH_M, DepthInitializer
from otpviz.tracking.tracker import HandTracker
from otpviz.types import Frame, TrackStatus

SMALL = Intrinsics.d435_depth(424, 240)
MOUNT = CameraMount(position_m=(0.0, 0.0, 1.1), tilt_deg=5.0)


def standing(x=0.0, y=1.6, facing=(0.0, -1.0), hand=None, height=1.7):
    """BODY_34 joints of a person standing at (x, y) facing ``facing``, the right hand hanging
    beside the hip or at ``hand`` (robot frame)."""
    fwd = np.array([*facing, 0.0]) / np.linalg.norm(facing)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    k = height / B.TEMPLATE_HEIGHT_M
    j = B._standing(np.array([x, y, 0.0]), fwd, right, k, 0.0)
    rest_r = B._rest_hand(j, right, fwd, k, "normal", side=1)
    rest_l = B._rest_hand(j, right, fwd, k, "normal", side=-1)
    B._place_arm(j, rest_r if hand is None else np.asarray(hand, float), right, fwd, k, side=1)
    B._place_arm(j, rest_l, right, fwd, k, side=-1)
    return j


def frames_of(poses, seed=0, intr=SMALL, mount=MOUNT):
    renderer, rng = Renderer(intr, mount), np.random.default_rng(seed)
    out = []
    for k, j in enumerate(poses):
        clean, _ = renderer.render(body_mesh(j))
        units = np.clip(np.round(NoiseModel().apply(clean, intr.fx, rng) / DEPTH_SCALE), 0, 65535).astype(np.uint16)
        out.append((Frame(units, DEPTH_SCALE, intr, k / 30, k, 0.0), clean))
    return out


def track(poses, chest_height=None):
    """Body and hand tracking over the poses: [(body estimate, hand observation or None)]."""
    body = BodyTracker(MOUNT, chest_height_m=chest_height)
    tracker = HandTracker(initializer=DepthInitializer(MOUNT), mount=MOUNT)
    out, hand = [], None
    for frame, _ in frames_of(poses):
        est = body.update(frame.depth, frame.depth_scale, frame.intrinsics, frame.timestamp_s, hand)
        obs = tracker.process(frame, est)[-1]
        hand = obs.position_robot if obs.status is not TrackStatus.LOST else None
        out.append((est, obs))
    return out


def test_block_min_depth_keeps_the_nearest_valid_depth():
    d = np.zeros((8, 8), np.uint16)
    d[1, 2], d[2, 1], d[6, 7] = 2000, 1500, 900
    np.testing.assert_allclose(block_min_depth(d, 0.001, 4), [[1.5, 0.0], [0.0, 0.9]])
    np.testing.assert_allclose(block_min_depth(d.astype(np.float32) / 1000, 1.0, 4), [[1.5, 0.0], [0.0, 0.9]])


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 40), st.integers(1, 40), st.integers(1, 7), st.integers(0, 2**32 - 1))
def test_block_min_depth_equals_the_minimum_over_each_block(h, w, k, seed):
    """Any size (the image cropped to whole blocks), any block; 0 and NaN are no data."""
    rng = np.random.default_rng(seed)
    units = rng.integers(0, 4000, (h, w)).astype(np.uint16)
    units[rng.random((h, w)) < 0.4] = 0
    hb, wb = h // k, w // k
    blocks = units[: hb * k, : wb * k].reshape(hb, k, wb, k).swapaxes(1, 2).reshape(hb, wb, k * k).astype(float)
    blocks[blocks == 0] = np.inf
    expected = np.min(blocks, axis=2, initial=np.inf)
    expected[~np.isfinite(expected)] = 0.0
    np.testing.assert_allclose(block_min_depth(units, 0.001, k), expected * 0.001, rtol=1e-6)
    meters = units.astype(np.float32) / 1000
    meters[units == 0] = np.nan
    np.testing.assert_allclose(block_min_depth(meters, 1.0, k), expected * 0.001, rtol=1e-6)


def test_grid_points_are_the_deprojected_pixels_in_the_robot_frame():
    z = np.random.default_rng(0).uniform(0.5, 3.0, (SMALL.height, SMALL.width)).astype(np.float32)
    _, _, pts = grid_blobs(z, MOUNT.robot_rays(ray_table(SMALL)), MOUNT.position_m, ((-9, 9),) * 3, 0.5)
    for u, v in ((0, 0), (211, 120), (423, 239)):
        expected = MOUNT.to_robot(deproject_pixel(SMALL, u, v, float(z[v, u])))
        np.testing.assert_allclose(pts[v, u], expected, atol=1e-5)


@pytest.mark.parametrize("facing, tolerance_m", [((0.0, -1.0), 0.06), ((1.0, 0.0), 0.10)], ids=["facing the robot", "in profile"])
def test_chest_of_a_standing_person(facing, tolerance_m):
    """In profile the visible torso is its side, and the torso's depth offset (fitted on dev
    renders, mostly seen from the front) is a few centimetres short."""
    poses = [standing(x=0.3, y=1.8, facing=facing)] * 6
    est, _ = track(poses)[-1]
    assert est.status is BodyStatus.TRACKED
    assert np.linalg.norm(est.chest - poses[0][B.CHEST]) < tolerance_m
    assert np.linalg.norm(est.velocity) < 0.1  # standing still (the chest's noise: some cm a frame)


def test_hanging_hand_beside_the_hip_is_found_and_tracked():
    poses = [standing(x=0.2, y=1.9)] * 8
    truth = hand_center(poses[0])
    est, obs = track(poses)[-1]
    found = DepthInitializer(MOUNT).hand_on_body(est)
    assert np.linalg.norm(found - truth) < 0.08  # the end of the arm, not the thigh beside it
    assert obs.status is not TrackStatus.LOST and np.linalg.norm(obs.position_robot - truth) < 0.03


@pytest.mark.parametrize("reaching", [False, True], ids=["hanging", "reaching"])
def test_a_hand_is_the_free_end_of_an_arm_and_a_chest_or_thigh_is_not(reaching):
    """On a rendered body the body's points around a hand lie one way (up the forearm); around
    the chest, a thigh or a reaching forearm's middle, all round."""
    j = standing(x=0.1, y=1.5, hand=np.array([-0.15, 1.0, 1.1]) if reaching else None)
    est, _ = track([j] * 8)[-1]
    init = DepthInitializer(MOUNT)
    assert init.inside_surface(MOUNT.to_camera(hand_center(j)), est) == ""
    surfaces = {"chest": j[B.CHEST] + [0.0, -0.1, 0.0], "thigh": (j[B.R_HIP] + j[B.R_KNEE]) / 2 + [0.0, -0.08, 0.0]}
    if reaching:
        surfaces["forearm"] = (j[B.R_ELBOW] + j[B.R_WRIST]) / 2
    for name, p in surfaces.items():
        assert "inside a surface" in init.inside_surface(MOUNT.to_camera(p), est), name
    assert init.inside_surface(MOUNT.to_camera(j[B.CHEST]), None) == ""  # no tracked body: nothing to judge by


def test_the_head_and_the_upper_arm_are_not_the_hand():
    """A hand's centre never rises above its shoulder (skeletons: at most 5 cm) nor comes nearer
    it than 0.3 m: higher is the head, nearer is the arm with its hand out of sight. Judged
    against the body track's own shoulder, the rest of the arm's limits kept clear."""
    est, _ = track([standing(x=0.1, y=1.8)] * 8)[-1]
    init = DepthInitializer(MOUNT)
    sh, right, up = est.right_shoulder, est.right, np.array([0.0, 0.0, 1.0])
    out = sh + 0.35 * right  # out beside the shoulder, clear of the body's core and its reach limits
    assert init.implausible(MOUNT.to_camera(out + 0.05 * up), est) == ""
    assert "cannot be the right hand" in init.implausible(MOUNT.to_camera(out + 0.25 * up), est)
    assert "cannot be the right hand" in init.implausible(MOUNT.to_camera(est.chest + [0.0, 0.0, 0.4]), est)  # the head
    assert init.inside_surface(MOUNT.to_camera(out), est) == ""
    assert "m from the shoulder: the arm" in init.inside_surface(MOUNT.to_camera(sh - 0.25 * up), est)


def test_an_arm_running_on_behind_a_nearer_surface_near_its_shoulder_is_no_hand():
    """A track within 0.5 m of the shoulder whose region runs on behind something nearer the
    camera, farther out along the arm than the point tracked, is a forearm with its hand behind
    that surface; a region running on behind it nearer the shoulder, or a point out at a hand's
    reach, is not judged so."""
    est, _ = track([standing(x=0.1, y=1.8)] * 8)[-1]
    init = DepthInitializer(MOUNT)
    sh, down = est.right_shoulder, np.array([0.0, 0.0, -1.0])
    forearm = sh + 0.35 * down
    cam = MOUNT.to_camera
    assert "behind a nearer surface" in init.behind_surface(cam(forearm), cam((sh + 0.42 * down)[None]), est)
    assert init.behind_surface(cam(forearm), cam((sh + 0.30 * down)[None]), est) == ""
    assert init.behind_surface(cam(sh + (STUMP_REACH_M + 0.02) * down), cam((sh + 0.6 * down)[None]), est) == ""
    assert init.behind_surface(cam(forearm), np.zeros((0, 3)), est) == ""
    assert init.behind_surface(cam(forearm), cam((sh + 0.42 * down)[None]), None) == ""  # no body: nothing to judge by


@settings(max_examples=100, deadline=None)
@given(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.integers(5, 40))
def test_shell_resultant_closed_form(ux, uy, uz, n):
    from otpviz.tracking.init import SHELL_M, SHELL_MIN_POINTS, shell_resultant

    u = np.array([ux, uy, uz])
    if np.linalg.norm(u) < 0.1:
        u = np.array([1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    p = np.array([0.1, 1.5, 1.0])
    r = np.linspace(SHELL_M[0] + 1e-3, SHELL_M[1] - 1e-3, n)
    one_way = p + r[:, None] * u
    assert shell_resultant(one_way, p) == pytest.approx(1.0)
    both_ways = np.concatenate([one_way, p - r[:, None] * u])
    assert shell_resultant(both_ways, p) == pytest.approx(0.0, abs=1e-9)
    outside = p + np.concatenate([r * 0.5, r * 2.0])[:, None] * u  # nearer than the shell or beyond it
    assert shell_resultant(outside, p) is None
    assert shell_resultant(one_way[: SHELL_MIN_POINTS - 1], p) is None


def test_an_arm_pointing_at_the_camera():
    """The end of a reach: the hand 0.5 m in front of the chest at camera height, the forearm
    foreshortened along the camera's axis."""
    otp = np.array([-0.05, 0.75, 1.1])
    start = standing(x=0.1, y=1.3)
    rest = hand_center(start)
    poses = [standing(x=0.1, y=1.3, hand=rest + (otp - rest) * s) for s in np.linspace(0.0, 1.0, 12)]
    poses += [poses[-1]] * 4
    _, obs = track(poses, chest_height=float(start[B.CHEST, 2]))[-1]
    assert obs.status is not TrackStatus.LOST
    assert np.linalg.norm(obs.position_robot - hand_center(poses[-1])) < 0.03


def test_a_person_who_walks_off_with_the_arm_held_out_is_followed():
    """Standing with the hand held out 0.45 m in front (the chest is held where they stand: the
    arm hides part of the torso), then walking towards the robot at 0.8 m/s with the arm still
    out: the chest follows them along the approach. (Held for good it fell 0.45 m behind; the
    arm still pulls the measured chest some 15 cm sideways.)"""
    ys = [2.2] * 6 + list(2.2 - 0.8 * np.arange(1, 25) / 30)
    poses = [standing(x=0.1, y=y, hand=[0.1, y - 0.45, 1.05]) for y in ys]
    out = track(poses)
    along = [abs(est.chest[1] - poses[k][B.CHEST][1]) for k, (est, _) in enumerate(out)]
    assert max(along[:6]) < 0.03  # standing: held
    assert max(along[-12:]) < 0.1


def test_a_hand_in_profile_is_found_on_the_camera_side():
    """Passing the robot with the right side towards it: the right hand hangs between the
    camera and the hip; the body finder picks it, not the thigh behind it."""
    poses = [standing(x=x, y=1.6, facing=(1.0, -0.2)) for x in np.linspace(-0.2, 0.4, 6)]
    out = track(poses)
    assert out[0][1].events == ("initialized",)
    # the hand's centre within its size: the finder takes the end of the arm
    assert np.linalg.norm(out[0][1].position_robot - hand_center(poses[0])) < 0.07
    assert all(obs.status is not TrackStatus.LOST for _, obs in out)


@pytest.mark.xfail(strict=True, reason="known limitation: a hand hanging beside a walking person drifts up "
                   "the arm between re-anchors (README, known limitations)")
def test_a_hand_hanging_beside_a_walking_person_stays_tracked():
    poses = [standing(x=x, y=1.6, facing=(1.0, -0.2)) for x in np.linspace(-0.2, 0.4, 20)]
    errors = [np.linalg.norm(obs.position_robot - hand_center(poses[k]))
              for k, (_, obs) in enumerate(track(poses)) if obs.position_robot is not None]
    assert len(errors) == len(poses) and max(errors) < 0.05


def test_a_person_walking_in_from_the_edge_of_the_view():
    """Out of view, and then with the torso cut by the image's edge: no body and no hand (LOST,
    never a guess); once the torso is in view, the chest is tracked and the hand found at once."""
    xs = np.linspace(2.6, 0.4, 30)
    poses = [standing(x=x, y=1.8, facing=(-1.0, -0.4)) for x in xs]
    out = track(poses)
    first_in = [e.status for e, _ in out].index(BodyStatus.TRACKED)
    assert first_in > 10 and all(obs.status is TrackStatus.LOST for _, obs in out[:first_in])
    for k in range(first_in, len(out)):
        assert np.linalg.norm(out[k][0].chest - poses[k][B.CHEST]) < 0.08
    # the hand is found as the torso comes into view, and not first something else 0.37 m off
    # (the other hand, on its own side of the chest) as it was before
    for k in (first_in, first_in + 1):
        found = out[k][1].position_robot
        assert found is not None and np.linalg.norm(found - hand_center(poses[k])) < 0.07


def test_a_person_who_stops_with_the_torso_cut_by_the_edge_stays_where_they_stopped():
    """A person walks towards the image's right edge and stops there, the torso cut (partial) for
    a second: the chest stays with them, held at the visible torso's range and beyond its inner
    edge. The track's constant-velocity prediction carried them on 0.2 m out of view."""
    xs = [*np.linspace(0.6, 1.5, 19), *[1.5] * 30]
    poses = [standing(x=x, y=1.8, facing=(0.0, -1.0)) for x in xs]
    out = track(poses)
    cut = [k for k, (e, _) in enumerate(out) if e.status is BodyStatus.PARTIAL]
    assert len([k for k in cut if k >= 19]) == 30  # partial all the while they stand there
    for k in cut:
        assert np.linalg.norm(out[k][0].chest[:2] - poses[k][B.CHEST][:2]) < 0.06, k


def test_a_hand_reaching_into_view_from_a_cut_torso_stays_tracked():
    """The torso cut by the image's right edge and never tracked (the body says lost, but a
    person in view): the hand reaching into the middle of the image is tracked in every frame.
    It used to be dropped every other frame as "the person is out of view"."""
    poses = [standing(x=1.0, y=1.1, facing=(0.0, -1.0), hand=(0.35, 0.55, 1.05)) for _ in range(8)]
    out = track(poses)
    assert all(e.status is BodyStatus.LOST and e.in_view for e, _ in out)
    for (_, obs), j in zip(out, poses):
        assert obs.status is not TrackStatus.LOST, obs.reason
        assert np.linalg.norm(obs.position_robot - hand_center(j)) < 0.04


def test_a_hand_stays_tracked_when_only_its_arm_is_in_view():
    """A person stepping out of the view to the right, reaching into it: once the blob in view
    is too small for a person (the torso has left), the arm is still part of one, and the hand
    stays tracked until it leaves the view too."""
    poses = [standing(x=x, y=1.2, facing=(0.0, -1.0), hand=(x - 0.55, 0.75, 1.1)) for x in np.linspace(0.8, 1.5, 12)]
    arm_only = 0
    for (est, obs), (_, clean), j in zip(track(poses), frames_of(poses), poses):
        if hand_visible(SMALL, MOUNT, clean, hand_center(j), NoiseModel().max_range_m) and "largest blob" in est.reason:
            arm_only += 1
            assert est.status is BodyStatus.LOST and est.in_view
            assert obs.status is TrackStatus.TRACKING, obs.reason
            assert np.linalg.norm(obs.position_robot - hand_center(j)) < 0.04
    assert arm_only >= 1


def test_an_arm_running_into_the_left_no_depth_band_is_not_tracked():
    """The hand reaching sideways into the D435's no-depth band at the image's left: tracked
    while clear of it; once in it, lost, instead of the tracker sliding up the forearm that
    is still in view (it used to, 10-20 cm from the hand)."""
    poses = [standing(x=-0.3, y=1.25, facing=(0.0, -1.0), hand=(x, 1.0, 1.15)) for x in np.linspace(-0.55, -0.9, 12)]
    lost_reasons = set()
    for (_, obs), j in zip(track(poses), poses):
        hand = MOUNT.to_camera(hand_center(j))
        u, _ = project(SMALL, hand)
        clear_px = u - SMALL.fx * STEREO_BASELINE_M / hand[2]  # from the band's edge
        if obs.status is TrackStatus.LOST:
            lost_reasons.add(obs.reason.split(":")[0])
        else:
            assert np.linalg.norm(obs.position_robot - hand_center(j)) < 0.06
        if clear_px > SMALL.fx * 0.10 / hand[2]:
            assert obs.status is not TrackStatus.LOST, obs.reason
        elif clear_px < 0:
            assert obs.status is TrackStatus.LOST
    assert any("no-depth band" in r for r in lost_reasons), lost_reasons


def test_a_limb_cut_by_the_image_border_is_not_taken_for_the_hand():
    """The right side of the person beyond the image's left border, hand out of view: what the
    border (there: the D435's no-depth band) cuts looks like the end of an arm, but the tracker
    says lost instead of starting on it (it took a point 36 cm from the hand)."""
    poses = [standing(x=-0.95, y=1.1, facing=(0.0, -1.0)) for _ in range(6)]
    (frame, clean), = frames_of(poses[:1])
    assert not hand_visible(SMALL, MOUNT, clean, hand_center(poses[0]), NoiseModel().max_range_m)
    out = track(poses)
    assert all(e.status is BodyStatus.TRACKED for e, _ in out)
    assert all(obs.status is TrackStatus.LOST for _, obs in out)


def test_hand_visibility_rule():
    """In view and not behind something: visible; behind the torso or out of the image: not."""
    renderer = Renderer(SMALL, MOUNT)
    front = standing(y=1.6)  # the right hand hangs beside the hip, in view
    clean, _ = renderer.render(body_mesh(front))
    assert hand_visible(SMALL, MOUNT, clean, hand_center(front), 6.0)
    back = standing(y=1.6, facing=(0.0, 1.0), hand=front[B.CHEST] + [0.0, 0.25, -0.1])  # behind its own back
    clean, _ = renderer.render(body_mesh(back))
    assert not hand_visible(SMALL, MOUNT, clean, hand_center(back), 6.0)
    assert not hand_visible(SMALL, MOUNT, clean, np.array([3.0, 1.0, 1.0]), 6.0)  # far outside the view
    # held out with the fingers pointing away from the camera: the palm, 9.5 cm in front of the
    # hand's centre, is what the camera sees there, and it is the hand's own
    palm_first = standing(y=1.6, hand=(0.25, 1.1, 1.1))
    ray = MOUNT.to_robot(np.zeros(3)) - palm_first[B.R_HAND]
    palm_first[B.R_TIP] = palm_first[B.R_HAND] - 0.10 * ray / np.linalg.norm(ray)
    clean, _, parts = renderer.render_parts(body_mesh(palm_first))
    centre = hand_center(palm_first)
    assert hand_visible(SMALL, MOUNT, clean, centre, 6.0, parts)
    assert not hand_visible(SMALL, MOUNT, clean, centre, 6.0)  # the depth test alone took it for hidden


def test_a_leg_continues_below_a_knee_and_a_thigh_lies_inwards_of_a_hanging_hand():
    from otpviz.tracking.init import _on_leg

    axis = np.array([0.0, 1.6, 1.25])  # the chest: the body's vertical axis
    knee = np.array([0.1, 1.35, 0.5])  # a knee forwards in a stride
    shin = np.array([knee + [0.0, 0.01 * i, -0.13 - 0.03 * i] for i in range(5)])
    assert _on_leg(shin, knee, axis)
    hand = np.array([-0.3, 1.6, 0.8])  # hanging beside the hip, 0.3 m out from the axis
    thigh = np.array([hand + [0.04, -0.02, -0.13 - 0.03 * i] for i in range(5)])  # 4 cm inwards
    assert not _on_leg(thigh, hand, axis)
    assert not _on_leg(np.empty((0, 3)), hand, axis)


def test_a_re_anchor_never_takes_the_other_hand_swinging_forwards():
    """Walking, the left hand swings 0.45 m ahead of the chest, where a right hand reaching
    across the body would be. A fresh search may take such a hand; a re-anchor of a tracked
    right hand may not."""
    chest = np.array([0.0, 1.6, 1.25])
    body = BodyEstimate(t=0.0, status=BodyStatus.TRACKED, chest=chest, heading=np.array([0.0, -1.0]),
                        right_shoulder=chest + [-0.17, 0.0, 0.16], left_shoulder=chest + [0.17, 0.0, 0.16])
    left_hand = (chest + [0.15, -0.45, -0.25])[None]  # 0.15 m to the left
    init = DepthInitializer(MOUNT)
    assert init._arm_score(body, left_hand, "right")[0][0]
    assert not init._arm_score(body, left_hand, "right", across=False)[0][0]


def test_a_hand_found_lies_on_its_own_side_of_the_chest_and_a_tracked_one_within_the_slack():
    """The other hand swinging forwards below the chest, 4 cm to the left of the chest across the
    heading: never found as the right hand, though a right hand tracked there stays plausible
    (every limit widened by the 5 cm slack); 2 cm to the right it is found."""
    chest = np.array([0.0, 1.6, 1.25])
    body = BodyEstimate(t=0.0, status=BodyStatus.TRACKED, chest=chest, heading=np.array([0.0, -1.0]),
                        right_shoulder=chest + [-0.17, 0.0, 0.16], left_shoulder=chest + [0.17, 0.0, 0.16])
    init = DepthInitializer(MOUNT)  # the person's right is robot -x here
    left_of_chest, right_of_chest = (chest + [0.04, -0.3, -0.4])[None], (chest + [-0.02, -0.3, -0.4])[None]
    assert not init._arm_score(body, left_of_chest, "right")[0][0]
    assert init._arm_score(body, left_of_chest, "right", init.slack_m)[0][0]
    assert init._arm_score(body, right_of_chest, "right")[0][0]


def test_a_re_anchor_never_pulls_a_reaching_hand_down_onto_a_knee():
    """A walker close to the camera: at the transfer the right hand is out in front at chest
    height, and the search on the body returns the forward knee, cut by the image's bottom edge,
    0.55 m lower (motion_normal_162's render). The track stays on the hand; a track hanging at
    the side (not reaching) may still be moved down to the end of its arm."""
    from types import SimpleNamespace

    chest = np.array([-0.15, 1.12, 1.23])
    body = BodyEstimate(t=0.0, status=BodyStatus.TRACKED, chest=chest, heading=np.array([0.0, -1.0]),
                        right_shoulder=chest + [-0.17, 0.0, 0.2], left_shoulder=chest + [0.17, 0.0, 0.2],
                        mask=np.ones((1, 1), bool), points=np.zeros((1, 1, 3)))
    init = DepthInitializer(MOUNT)
    knee = chest + [-0.14, -0.29, -0.56]
    init.hand_on_body = lambda body, across=True, intr=None: knee
    frame = SimpleNamespace(intrinsics=None)  # hand_on_body is stubbed: the frame only passes its intrinsics on
    reaching = chest + [0.05, -0.34, 0.02]
    assert init._arm_score(body, reaching[None], "right")[0][0]  # a plausible right hand
    assert init.reanchor(frame, body, MOUNT.to_camera(reaching)) is None
    elbow_at_side = chest + [-0.2, 0.0, -0.15]  # drifted up a hanging arm
    np.testing.assert_allclose(MOUNT.to_robot(init.reanchor(frame, body, MOUNT.to_camera(elbow_at_side))), knee, atol=1e-9)


def test_a_re_anchor_on_a_standing_body_keeps_a_track_that_is_more_the_end_of_the_arm():
    """The paper's setting: a standing person's hand is searched as an arm sticking out of the
    torso. When that search returns a thigh while the track is on the reaching hand, the track
    stays (a jump there ended the paper's prediction on the synthetic suite); a track drifted up
    to the elbow is replaced."""
    chest = np.array([0.0, 1.6, 1.25])
    body = BodyEstimate(t=0.0, status=BodyStatus.TRACKED, chest=chest, standing=True, heading=np.array([0.0, -1.0]),
                        right_shoulder=chest + [-0.17, 0.0, 0.16], left_shoulder=chest + [0.17, 0.0, 0.16],
                        mask=np.ones((1, 1), bool), points=np.zeros((1, 1, 3)))
    init = DepthInitializer(MOUNT)
    thigh, hand, elbow = chest + [-0.24, -0.05, -0.55], chest + [-0.2, -0.55, -0.1], chest + [-0.22, -0.2, -0.12]
    init._tip = lambda frame, strict: MOUNT.to_camera(thigh)
    assert init.reanchor(None, body, MOUNT.to_camera(hand)) is None
    np.testing.assert_allclose(MOUNT.to_robot(init.reanchor(None, body, MOUNT.to_camera(elbow))), thigh, atol=1e-9)
    np.testing.assert_allclose(MOUNT.to_robot(init.reanchor(None, body)), thigh, atol=1e-9)
