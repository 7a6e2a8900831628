"""One tracker frame judged against the sidecar's ground truth (renders, annotated recordings).

One definition for what ``eval`` counts and what the viewer's ``truth`` lane shows, so that a
user who scrubs to a frame eval counted as wrong sees it marked there."""

from __future__ import annotations

import re

import numpy as np

#: a tracked hand this far from the true one is on something else (m)
OFF_HAND_M = 0.15

ON_HAND = "on the hand"
OFF_HAND = "off the hand (> 15 cm)"
#: reported tracked while the sidecar says the hand cannot be seen (its centre's pixel shows
#: something else), within OFF_HAND_M of it: most often the part of the hand still in view
HIDDEN_NEAR = "hand hidden, tracked near it"
HIDDEN_TRACKED = "hand hidden, tracked elsewhere"  # the tracker follows something else: TRACKED is not the hand
HIDDEN_SEEN = (HIDDEN_NEAR, HIDDEN_TRACKED)  # eval's hidden_tracked_frames: the hand hidden, reported tracked
MISSED = "hand in view, not tracked"  # lost or reported hidden while the hand could be seen
HIDDEN = "hand hidden"  # ... and not reported tracked: right
VERDICTS = (ON_HAND, OFF_HAND, HIDDEN_NEAR, HIDDEN_TRACKED, MISSED, HIDDEN)


def hand_error_m(position_robot: np.ndarray | None, truth: np.ndarray | None) -> float | None:
    """The distance from the tracked to the true hand (robot frame, m); None without either."""
    if position_robot is None or truth is None:
        return None
    return float(np.linalg.norm(np.asarray(position_robot, float) - np.asarray(truth, float)))


def verdict(seen: bool, position_robot: np.ndarray | None, truth: np.ndarray | None,
            visible: bool | None) -> str | None:
    """What a frame's tracker output is against the truth: one of VERDICTS, or None where the
    sidecar cannot tell (no visibility and no true hand). ``seen``: the tracker reports the hand
    (tracked or initialized); ``visible``: the sidecar says the hand can be seen (None: unknown)."""
    error = hand_error_m(position_robot, truth) if seen else None
    if visible is False:
        if not seen:
            return HIDDEN
        return HIDDEN_NEAR if error is not None and error <= OFF_HAND_M else HIDDEN_TRACKED
    if not seen:
        return MISSED if visible else None
    if error is None:
        return None
    return OFF_HAND if error > OFF_HAND_M else ON_HAND


#: how a run of frames with the hand hidden but reported tracked (HIDDEN_SEEN) began (see :func:`hidden_run_start`)
INITIALIZED_ON_IT = "initialized on what it tracks"  # a first initialization, or one after a loss
REANCHORED_ON_IT = "re-anchored on what it tracks"
KEPT_ON = "kept on as the hand went out of sight"
TAKEN_UP = "taken up after a `hidden` or unjudged frame"


def hidden_run_start(events: tuple[str, ...], initialized: bool, previous: str | None) -> str:
    """How a run of hidden-but-tracked frames began, from its first frame (``initialized``: the
    tracker reports INITIALIZED there, with ``events``) and the verdict of the frame before
    (``previous``, None at the first frame or where it could not be judged): whether the tracker
    found the wrong thing or followed the hand until it hid."""
    if initialized:
        return REANCHORED_ON_IT if "reanchored" in events else INITIALIZED_ON_IT
    return KEPT_ON if previous in (ON_HAND, OFF_HAND) else TAKEN_UP


def reason_kind(reason: str) -> str:
    """A tracker's reason for a frame without its measured figures, so that frames lost for the
    same reason count together ("hand region has only 12 points" -> "... only # points")."""
    return re.sub(r"\d+(?:\.\d+)?", "#", reason.strip()) or "(no reason given)"
