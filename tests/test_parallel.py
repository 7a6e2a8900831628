"""Batch work on Dask: the same figures from one worker, local workers and a real `dask
scheduler` with `dask worker`s on 127.0.0.1; a corrupt item among good ones; Ctrl-C leaves no
worker behind."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from otpviz.prediction.configs import CONFIGS
from conftest import BUNDLED, ENV, _free_port, wait_until, write_motions


pytestmark = pytest.mark.slow
DASK = Path(sys.executable).parent / "dask"


@pytest.fixture(scope="module")
def motions(tmp_path_factory):
    return write_motions(tmp_path_factory.mktemp("motions"), 60, seed=2)


def figures(path):
    data = json.loads(Path(path).read_text())
    return data["configs"], data["motions"]


@pytest.fixture()
def dask_cluster():
    """`dask scheduler` and two `dask worker`s on 127.0.0.1, stopped after the test."""
    port = _free_port()
    procs = [subprocess.Popen([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV, start_new_session=True)]
    address = f"tcp://127.0.0.1:{port}"
    procs.append(subprocess.Popen([str(DASK), "worker", address, "--nworkers", "2", "--nthreads", "1", "--no-dashboard",
                                   "--host", "127.0.0.1", "--death-timeout", "60"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV, start_new_session=True))
    try:
        from dask.distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for p in reversed(procs):
            os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            p.wait(30)


def test_one_worker_two_workers_and_a_scheduler_give_identical_figures(otpviz, motions, tmp_path, dask_cluster):
    runs = {"one": ("--workers", "1"), "two": ("--workers", "2"), "cluster": ("--scheduler", dask_cluster)}
    for name, args in runs.items():
        proc = otpviz("eval", motions, "-c", "all", "--json", tmp_path / f"{name}.json", *args)
        assert proc.returncode == 0, proc.stderr
    one = figures(tmp_path / "one.json")
    assert one == figures(tmp_path / "two.json") == figures(tmp_path / "cluster.json")
    assert len(one[1]) == 60 * len(CONFIGS)


def test_a_corrupt_recording_among_good_ones_is_named_and_the_rest_scored(otpviz, tmp_path):
    for name in ("a", "b"):
        shutil.copy(BUNDLED, tmp_path / f"{name}.db3")
        shutil.copy(BUNDLED.with_suffix(".json"), tmp_path / f"{name}.json")
    (tmp_path / "bad.db3").write_bytes(b"\0" * 4096)
    shutil.copy(BUNDLED.with_suffix(".json"), tmp_path / "bad.json")
    proc = otpviz("eval", tmp_path, "--workers", "2", "--json", tmp_path / "out.json")
    assert proc.returncode == 1
    assert "bad.db3" in proc.stderr and "Traceback" not in proc.stderr
    data = json.loads((tmp_path / "out.json").read_text())
    assert data["n_motions"] == 2 and set(data["tracking"]["recordings"]) == {"a", "b"}


def _descendants(pid):
    """PIDs of the processes whose ancestry includes ``pid`` (from /proc)."""
    parents = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    parents[int(entry)] = int(fh.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
    found, frontier = set(), {pid}
    while frontier:
        frontier = {p for p, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return found


def test_ctrl_c_cancels_the_batch_and_stops_the_local_workers(motions, tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "otpviz", "eval", str(motions), "-c", "all", "--workers", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    workers = wait_until(lambda: len(_descendants(proc.pid)) >= 2 and _descendants(proc.pid), 60, "the local workers")
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(60) == 130
    wait_until(lambda: not any(os.path.exists(f"/proc/{p}") for p in workers), 30, "the workers to stop")


def test_a_sweep_of_two_by_two_points(otpviz, motions, tmp_path):
    proc = otpviz("sweep", motions, "-c", "paper", "--set", "peak_drop_ratio=0.7,0.9", "--set",
                  "default_duration_s=1.0,1.24", "--json", tmp_path / "s.json", "--csv", tmp_path / "s.csv")
    assert proc.returncode == 0, proc.stderr
    data = json.loads((tmp_path / "s.json").read_text())
    names = [p["config"] for p in data["points"]]
    assert sorted(names) == sorted(f"paper:peak_drop_ratio={a},default_duration_s={b}" for a in ("0.7", "0.9")
                                   for b in ("1.0", "1.24"))
    best = [p["figures"]["lead_0.2_in_15cm"] for p in data["points"]]
    assert best == sorted(best, reverse=True)  # best first
    # each point is what eval gives for that configuration
    proc = otpviz("eval", motions, "-c", names[0], "--json", tmp_path / "e.json")
    assert json.loads((tmp_path / "e.json").read_text())["configs"][names[0]] == data["points"][0]["summary"]
    assert len((tmp_path / "s.csv").read_text().splitlines()) == 5


def test_an_unreachable_scheduler_is_one_line(otpviz, one_line_error, motions):
    one_line_error(otpviz("eval", motions, "--scheduler", "tcp://127.0.0.1:9"), "--scheduler", "cannot connect")
    one_line_error(otpviz("eval", motions, "--scheduler", "nonsense"), "--scheduler")
    one_line_error(otpviz("eval", motions, "--workers", "0"), "--workers")


def test_recordings_of_the_same_name_in_two_folders_both_count(otpviz, tmp_path):
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        for f in (BUNDLED, BUNDLED.with_suffix(".json")):
            shutil.copy(f, tmp_path / folder / f.name)
    proc = otpviz("eval", tmp_path / "a", tmp_path / "b", "--json", tmp_path / "out.json")
    assert proc.returncode == 0, proc.stderr
    data = json.loads((tmp_path / "out.json").read_text())
    assert data["n_motions"] == 2 and data["tracking"]["frames"] == 2 * json.loads(BUNDLED.with_suffix(".json").read_text())["n_frames"]


def _malloc_trim_threshold(_) -> str | None:
    return os.environ.get("MALLOC_TRIM_THRESHOLD_")


def test_local_workers_keep_glibcs_dynamic_mmap_threshold():
    # Dask's default MALLOC_TRIM_THRESHOLD_ made every image-sized array a fresh mmap: renders
    # ran 1.4x slower in a worker than in the main process
    from otpviz.evaluation.parallel import fan_out

    if "MALLOC_TRIM_THRESHOLD_" in os.environ:
        pytest.skip("MALLOC_TRIM_THRESHOLD_ is set in this shell, so every process inherits it")
    seen, failures = fan_out(_malloc_trim_threshold, [0, 1], ["a", "b"], workers=2)
    assert failures == [] and seen == [None, None]
