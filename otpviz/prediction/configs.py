"""The named predictor configurations and how to build a predictor from one: the registry."""

from __future__ import annotations

from dataclasses import replace

from otpviz.prediction.extended import ExtendedConfig, ExtendedPredictor
from otpviz.prediction.otp import OTPPredictor, PredictorConfig


class UnknownConfigError(ValueError):
    """A configuration name that is not in the registry; the message lists the known ones."""


def _paper_config(fix: bool, lin: bool, tf: bool) -> PredictorConfig:
    parts = [p for p, on in (("fix", fix), ("lin", lin), ("tf", tf)) if on]
    name = "+".join(parts) or "base"
    desc = ", ".join(
        [
            "initial fixation" if fix else "no fixation",
            "linear weights" if lin else "quadratic weights",
            "end-time update at speed peak" if tf else "fixed end time t_0 + 1.24 s",
        ]
    )
    return PredictorConfig(name=name, description=desc, initial_fixation=fix, linear_weights=lin, end_time_update=tf)


#: The paper's 2^3 feature combinations, all features first.
PAPER_CONFIGS: dict[str, PredictorConfig] = {
    c.name: c
    for c in (
        _paper_config(fix, lin, tf)
        for fix, lin, tf in (
            (True, True, True),
            (True, True, False),
            (True, False, True),
            (True, False, False),
            (False, True, True),
            (False, True, False),
            (False, False, True),
            (False, False, False),
        )
    )
}
#: Another name for the full method, as the paper evaluates it.
ALIASES = {"paper": "fix+lin+tf"}


#: Every configuration by name, in the order tables list them: the paper's eight, then ours.
CONFIGS: dict[str, PredictorConfig | ExtendedConfig] = {**PAPER_CONFIGS, "extended": ExtendedConfig()}


def resolve_configs(names: list[str] | None) -> list[PredictorConfig | ExtendedConfig]:
    """Configurations for CLI names: None or [] gives ``paper``; ``all`` gives every one. A
    configuration named twice (``-c all -c paper``) runs once, under the first name given."""
    if not names:
        names = ["paper"]
    out: list = []
    seen: set[str] = set()
    for raw in names:
        picked = list(CONFIGS) if raw == "all" else [ALIASES.get(raw, raw)]
        for name in picked:
            if name not in CONFIGS:
                known = ", ".join(["all", *ALIASES, *CONFIGS])
                raise UnknownConfigError(f"unknown config {raw!r} (known: {known})")
            if name in seen:
                continue
            seen.add(name)
            out.append(CONFIGS[name] if raw in CONFIGS or raw == "all" else replace(CONFIGS[name], name=raw))
    return out


def describe_configs() -> list[str]:
    """One line per configuration for ``otpviz eval --list-configs``."""
    aliases = {v: k for k, v in ALIASES.items()}
    return [f"{name + (f' (= {aliases[name]})' if name in aliases else ''):20s} {cfg.description}" for name, cfg in CONFIGS.items()]


def make_predictor(config, robot_position, human_position):
    """A fresh predictor for one reach; every predictor has ``update(t, hand, body=None)``."""
    if isinstance(config, ExtendedConfig):
        return ExtendedPredictor(config, robot_position, human_position)
    return OTPPredictor(config, robot_position, human_position)
