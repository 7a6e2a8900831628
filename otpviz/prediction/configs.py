"""The named predictor configurations and how to build a predictor from one."""

from __future__ import annotations

from dataclasses import replace

from otpviz.prediction.extended import ExtendedConfig, ExtendedPredictor
from otpviz.prediction.otp import ALIASES, PAPER_CONFIGS, OTPPredictor, PredictorConfig

#: Every configuration by name, in the order tables list them: the paper's eight, then ours.
CONFIGS: dict[str, PredictorConfig | ExtendedConfig] = {**PAPER_CONFIGS, "extended": ExtendedConfig()}


def resolve_configs(names: list[str] | None) -> list[PredictorConfig]:
    """Configurations for CLI names: None or [] gives ``paper``; ``all`` gives every one."""
    if not names:
        names = ["paper"]
    out: list[PredictorConfig] = []
    for raw in names:
        picked = list(CONFIGS) if raw == "all" else [ALIASES.get(raw, raw)]
        for name in picked:
            if name not in CONFIGS:
                known = ", ".join(["all", *ALIASES, *CONFIGS])
                raise KeyError(f"unknown config {raw!r} (known: {known})")
            cfg = CONFIGS[name] if raw in CONFIGS or raw == "all" else replace(CONFIGS[name], name=raw)
            if all(c.name != cfg.name for c in out):
                out.append(cfg)
    return out


def make_predictor(config, robot_position, human_position):
    """A fresh predictor for one reach; every predictor has ``update(t, hand, body=None)``."""
    if isinstance(config, ExtendedConfig):
        return ExtendedPredictor(config, robot_position, human_position)
    return OTPPredictor(config, robot_position, human_position)
