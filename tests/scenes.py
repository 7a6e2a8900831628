"""Analytic scenes that the tracker and the viewer tests share (camera frame, m)."""

import numpy as np

from otpviz.sources.analytic import Scene

SHOULDER = np.array([0.2, -0.05, 1.6])
COVER_RADIUS_M = 0.06


def forearm(end, covered: bool = False):
    """(shoulder, elbow, cover, scene): a torso with a capsule arm and no hand, ending at ``end``;
    ``covered``: with a sphere 25 cm nearer the camera than the arm 4 cm up from its end (the
    other arm, the torso), ``cover`` its centre (None in the open)."""
    end = np.asarray(end, float)
    elbow = 0.5 * (SHOULDER + end) + [0.05, 0.1, 0.05]
    scene = Scene().add_capsule([0, -0.25, 1.7], [0, 0.35, 1.7], 0.17)
    scene.add_capsule(SHOULDER, elbow, 0.045).add_capsule(elbow, end, 0.035)
    cover = None
    if covered:
        cover = end + 0.04 * (elbow - end) / np.linalg.norm(elbow - end) + [0.0, 0.0, -0.25]
        scene.add_sphere(cover, COVER_RADIUS_M)
    return SHOULDER.copy(), elbow, cover, scene
