"""otpviz: visual debugging of object-transfer-point prediction for human-initiated handovers."""

__version__ = "0.1.0"
