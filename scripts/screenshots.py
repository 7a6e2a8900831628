"""Remake the README's screenshots the way tests/test_viewer.py renders them: export the bundled
recording, open it in the headless native viewer, set the frame, save a screenshot; then the same
for the eval dashboard of the dev motions (``eval --rrd``), when the dev set is beside the project.

    .venv/bin/python scripts/screenshots.py
"""

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEV = ROOT.parent / "shared/datasets/dynamic-handover/dev"
FRAMES = {55: "frame 55: reaching, fine box red", 85: "frame 85: after the transfer, green"}


def main() -> None:
    from otpviz.viz.app import free_port, rerun_executable

    env = dict(os.environ, CI="1")
    with tempfile.TemporaryDirectory() as tmp:
        rrd = Path(tmp) / "bundled.rrd"
        subprocess.run([sys.executable, "-m", "otpviz", "export", str(ROOT / "recordings/standing_handover.db3"), "-o", str(rrd)],
                       check=True, env=env)
        port = free_port()
        viewer = subprocess.Popen([rerun_executable(), "--headless", "--bind", "127.0.0.1", "--port", str(port),
                                   "--window-size", "1600x900"], env=env, start_new_session=True)
        try:
            while socket.socket().connect_ex(("127.0.0.1", port)) != 0:
                time.sleep(0.2)
            import rerun.experimental as rx

            client = rx.ViewerClient(f"rerun+http://127.0.0.1:{port}/proxy")
            client.open(str(rrd))
            time.sleep(3)
            shots = {}
            for frame in FRAMES:
                client.set_time("frame", sequence=frame, play_state="paused")
                time.sleep(2)
                path = Path(tmp) / f"{frame}.png"
                client.save_screenshot(str(path))
                shots[frame] = cv2.imread(str(path))
            if DEV.is_dir():
                dash = Path(tmp) / "dashboard.rrd"
                subprocess.run([sys.executable, "-m", "otpviz", "eval", str(DEV), "-c", "paper", "-c", "extended",
                                "--rrd", str(dash)], check=True, env=env, stdout=subprocess.DEVNULL)
                client.open(str(dash))
                time.sleep(4)
                client.save_screenshot(str(ROOT / "docs/dashboard.png"))
        finally:
            os.killpg(viewer.pid, signal.SIGKILL)
    cv2.imwrite(str(ROOT / "docs/viewer.png"), shots[85])
    crops = []
    for frame, label in FRAMES.items():
        im = shots[frame][45:390, 0:955].copy()  # the 3D view
        cv2.putText(im, label, (20, 330), cv2.FONT_HERSHEY_SIMPLEX, 0.9, (255, 255, 255), 2, cv2.LINE_AA)
        crops.append(im)
    both = np.hstack(crops)
    both = cv2.resize(both, (both.shape[1] * 2 // 3, both.shape[0] * 2 // 3), interpolation=cv2.INTER_AREA)
    cv2.imwrite(str(ROOT / "docs/boxes_early_late.png"), both)


if __name__ == "__main__":
    main()
