"""Body and hand tracking on depth frames."""

import cv2

# OpenCV's thread pool costs more than it saves on the trackers' small images (a 106-cell grid,
# windows of about 100 x 100 pixels): body + hand at 640x480 took 1.42-1.61 ms median with it and
# 1.36-1.57 ms on one thread, in 8 alternating runs on this 2-core machine (the figures are the
# same). Set once for the process; nothing in otpviz uses OpenCV on large images.
cv2.setNumThreads(1)
