"""Shared fixtures. The public dev set is read in place (never copied); tests that need it skip
with a reason when it is absent."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DEV_SET = ROOT.parent / "shared" / "datasets" / "dynamic-handover" / "dev"
sys.path.insert(0, str(Path(__file__).resolve().parent))  # test helpers (rosbag1_writer)


@pytest.fixture(scope="session")
def dev_set() -> Path:
    if not (DEV_SET / "motion_normal_0.csv").exists():
        pytest.skip(f"dev dataset not found at {DEV_SET}")
    return DEV_SET
