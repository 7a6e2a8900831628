"""otpviz: visual debugging of object-transfer-point prediction for human-initiated handovers."""

__version__ = "0.1.0"

from pathlib import Path as _Path

#: the project checkout this package runs from (an editable install); data paths hang off it
PROJECT_ROOT = _Path(__file__).resolve().parent.parent
#: the default recording every viewer command runs on
BUNDLED_RECORDING = PROJECT_ROOT / "recordings" / "standing_handover.db3"
#: the public dev set, read in place beside the project (never copied into it)
DEV_SET = PROJECT_ROOT.parent / "shared" / "datasets" / "dynamic-handover" / "dev"
