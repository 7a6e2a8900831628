"""The named predictor configurations and how to build a predictor from one: the registry."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import replace
from pathlib import Path

from otpviz.prediction.extended import ExtendedConfig, ExtendedPredictor
from otpviz.prediction.learned import LEARNED_WEIGHTS, LearnedConfig, LearnedPredictor, provenance
from otpviz.bounds import show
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
CONFIGS: dict[str, PredictorConfig | ExtendedConfig] = {**PAPER_CONFIGS, "extended": ExtendedConfig(), "learned": LearnedConfig()}


def resolve_configs(names: list[str] | None) -> list[PredictorConfig | ExtendedConfig]:
    """Configurations for CLI names: None or [] gives ``paper``; ``all`` gives every one;
    ``NAME:FIELD=VALUE,...`` is NAME with those fields overridden, under that whole name (so two
    parameter sets sit side by side). A configuration named twice (``-c all -c paper``) runs
    once, under the first name given."""
    if not names:
        names = ["paper"]
    out: list = []
    seen: set = set()
    for raw in names:
        base, _, overrides = raw.partition(":")
        if base == "all" and overrides:
            raise UnknownConfigError(f"config {raw!r}: 'all' takes no overrides; give them to one configuration "
                                     f"(-c paper:{overrides})")
        picked = list(CONFIGS) if base == "all" and not overrides else [ALIASES.get(base, base)]
        for name in picked:
            if name not in CONFIGS:
                known = ", ".join(["all", *ALIASES, *CONFIGS])
                raise UnknownConfigError(f"unknown config {base!r} (known: {known})")
            cfg = override(CONFIGS[name], overrides, raw) if overrides else CONFIGS[name]
            if raw not in CONFIGS and raw != "all":
                cfg = replace(cfg, name=raw)
            key = replace(cfg, name="", description="")  # the same parameters under two names run once
            if key in seen:
                continue
            seen.add(key)
            out.append(cfg)
    return out


#: fields a command line may not override: names, and fitted constants
FIXED_FIELDS = ("name", "description", "walking_weights")


def override(cfg, text: str, raw: str):
    """``cfg`` with ``FIELD=VALUE,...`` set; each value parsed as the field's default is typed
    (a tuple as numbers separated by ``/``). UnknownConfigError (one line) for a bad field or value."""
    fields = {f.name for f in dataclasses.fields(cfg)} - set(FIXED_FIELDS)
    changes = {}
    for item in text.split(","):
        field, eq, value = item.partition("=")
        field = field.strip()
        if field not in fields:
            raise UnknownConfigError(f"config {raw!r}: {field!r} is not a field of {cfg.name} "
                                     f"(fields: {', '.join(sorted(fields))})")
        if not eq or not value.strip():
            raise UnknownConfigError(f"config {raw!r}: {field!r} needs a value ({raw.partition(':')[0]}:{field}=VALUE; now "
                                     f"{show(getattr(cfg, field))})")
        changes[field] = _parse(getattr(cfg, field), value.strip(), raw, field)
    try:
        return replace(cfg, **changes)
    except ValueError as exc:
        raise UnknownConfigError(f"config {raw!r}: {exc}") from None


def _parse(default, value: str, raw: str, field: str):
    try:
        if isinstance(default, bool):
            if value.lower() not in ("true", "false", "1", "0"):
                raise ValueError(value)
            return value.lower() in ("true", "1")
        if isinstance(default, int):
            return int(value)
        if isinstance(default, str):
            return value
        if isinstance(default, tuple):
            out = tuple(float(v) for v in value.split("/"))
            if len(out) != len(default) or not all(map(math.isfinite, out)):
                raise UnknownConfigError(f"config {raw!r}: {field} takes {len(default)} finite numbers separated by / "
                                         f"(now {show(default)}), got {value!r}")
            return out
        out = float(value)
        if not math.isfinite(out):
            raise ValueError(value)
        return out
    except UnknownConfigError:
        raise
    except ValueError:
        kind = {bool: "true or false", int: "an integer", float: "a finite number"}.get(type(default), type(default).__name__)
        raise UnknownConfigError(f"config {raw!r}: {field}={value!r} is not {kind}") from None


def describe_configs() -> list[str]:
    """One line per configuration for ``otpviz eval --list-configs``."""
    aliases = {v: k for k, v in ALIASES.items()}
    return [f"{name + (f' (= {aliases[name]})' if name in aliases else ''):20s} {cfg.description}" for name, cfg in CONFIGS.items()]


def make_predictor(config, robot_position, human_position):
    """A fresh predictor for one reach; every predictor has ``update(t, hand, body=None)``."""
    if isinstance(config, LearnedConfig):
        return LearnedPredictor(config, robot_position, human_position)
    if isinstance(config, ExtendedConfig):
        return ExtendedPredictor(config, robot_position, human_position)
    return OTPPredictor(config, robot_position, human_position)


def trained_motions(config) -> frozenset[str]:
    """The motions, by name, whose files fitted this configuration: scores on them are optimistic.
    ``learned``'s weights list theirs in their provenance; ``extended``'s linear prior (half of
    ``learned``'s walk-by prior) was fitted on the walk-by ones of the shipped weights' (dev motions
    0-249, scripts/fit_extended.py), not on the hesitant motions only ``learned``'s hesitant models
    saw; the paper's configurations fit nothing."""
    names: set[str] = set()
    read: dict[Path, dict] = {}  # each weights file read once

    def listed(weights: Path, key: str) -> set[str]:
        weights = weights.resolve()
        if weights not in read:
            read[weights] = _provenance_or_empty(weights)
        return set(read[weights].get(key, ()))

    if isinstance(config, LearnedConfig):
        names |= listed(Path(config.weights_file) if config.weights_file else LEARNED_WEIGHTS, "trained_motions")
    if isinstance(config, ExtendedConfig) and config.walking_weights == ExtendedConfig().walking_weights:  # learned too
        names |= listed(LEARNED_WEIGHTS, "trained_motions") - listed(LEARNED_WEIGHTS, "hesitant_motions")
    return frozenset(names)


def _provenance_or_empty(weights: Path) -> dict:
    try:
        return provenance(weights)
    except (KeyError, ValueError, OSError):  # weights without a provenance list nothing
        return {}
