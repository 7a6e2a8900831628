"""Shared fixtures. The public dev set is read in place (never copied); tests that need it skip
with a reason when it is absent. ``slow`` marks the tests that start processes or viewers:
``pytest -m "not slow"`` is the quick loop, CI runs everything."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DEV_SET = ROOT.parent / "shared" / "datasets" / "dynamic-handover" / "dev"
VARIATION_SET = DEV_SET.with_name("dev-variation")
BUNDLED = ROOT / "recordings" / "standing_handover.db3"
ENV = dict(os.environ, CI="1", PYTHONFAULTHANDLER="1")  # no analytics; a crash prints where it happened
sys.path.insert(0, str(Path(__file__).resolve().parent))  # test helpers (rosbag1_writer)


@pytest.fixture(scope="session")
def dev_set() -> Path:
    if not (DEV_SET / "motion_normal_0.csv").exists():
        pytest.skip(f"dev dataset not found at {DEV_SET}")
    return DEV_SET


@pytest.fixture(scope="session")
def variation_set() -> Path:
    """dev-variation: hesitant and re-approaching people."""
    if not (VARIATION_SET / "motion_variation_4_skeleton.npz").exists():
        pytest.skip(f"dev-variation dataset not found at {VARIATION_SET}")
    return VARIATION_SET


def _otpviz(*args, cwd=None, timeout=600, env=None):
    return subprocess.run([sys.executable, "-m", "otpviz", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout, env=ENV if env is None else env)


@pytest.fixture(scope="session")
def otpviz():
    """Run the command line as a user does: a real process; returns the CompletedProcess."""
    return _otpviz


def _assert_one_line_error(proc, *fragments):
    err = proc.stderr.strip()
    assert proc.returncode != 0, proc.stdout
    assert "Traceback" not in proc.stderr, proc.stderr
    assert len(err.splitlines()) == 1, err
    assert err.startswith("otpviz: error:"), err
    for f in fragments:
        assert f in err, err


@pytest.fixture(scope="session")
def one_line_error():
    """``one_line_error(proc, *fragments)``: a failed run that said one line naming them."""
    return _assert_one_line_error


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture()
def free_port() -> int:
    return _free_port()


def wait_until(condition, timeout_s: float, what: str, every_s: float = 0.05):
    """Poll ``condition()`` until it returns something other than None or False; fail naming
    ``what`` on timeout."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        got = condition()
        if got is not None and got is not False:
            return got
        time.sleep(every_s)
    pytest.fail(f"timed out after {timeout_s:.0f} s waiting for {what}")


@pytest.fixture(scope="session")
def poll():
    return wait_until


def write_motions(folder: Path, count: int, seed: int) -> Path:
    """``count`` synthetic static handovers in the dataset's file format, in ``folder``."""
    from otpviz.evaluation.datasets import save_motion
    from otpviz.evaluation.synthetic import static_handover_set

    for m in static_handover_set(count, seed=seed):
        save_motion(m, folder)
    return folder
