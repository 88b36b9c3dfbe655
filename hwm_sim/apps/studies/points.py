"""Named sets of operating points of the control study (``config/control_points.yaml``).

A set is a grid of spin speeds x unbalances with a role: ``tuning`` (a design may be tuned on
it), ``heldout`` (declared before it is run, run once to judge a fixed design) or ``seen`` (a
held-out set whose results were looked at: reported, never counted as held out).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from hwm_sim.apps.errors import UsageError
from hwm_sim.core.config import SPEED_RPM_RANGE, config_dir, unknown_keys_message
from hwm_sim.core.inputs import load_yaml

POINTS_FILE = "control_points.yaml"
ROLES = ("tuning", "heldout", "seen")
KEYS = ("role", "note", "speeds_rpm", "unbalances_kg")


@dataclass(frozen=True)
class PointSet:
    """One named grid of operating points and what it may be used for."""
    name: str
    role: str
    note: str
    speeds_rpm: tuple[float, ...]
    unbalances_kg: tuple[float, ...]


def _numbers(path: Path, name: str, key: str, value, lo: float, hi: float) -> tuple[float, ...]:
    where = f"{path}: {name}.{key}"
    if not isinstance(value, list) or not value:
        raise UsageError(f"{where} must be a non-empty list of numbers, got {value!r}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo < v <= hi:
            raise UsageError(f"{where}: {v!r} is not a number in ({lo:g}, {hi:g}]")
        out.append(float(v))
    return tuple(out)


def load_point_sets(path: str | Path | None = None) -> dict[str, PointSet]:
    """Every set of the points file (default: the packaged ``config/control_points.yaml``)."""
    path = Path(path) if path is not None else config_dir() / POINTS_FILE
    doc = load_yaml(path, "control study points", UsageError)
    if not isinstance(doc, dict) or not doc:
        raise UsageError(f"{path}: expected a mapping of point-set names, got {type(doc).__name__}")
    sets = {}
    for name, body in doc.items():
        if not isinstance(body, dict):
            raise UsageError(f"{path}: {name} must be a mapping with {', '.join(KEYS)}")
        problem = unknown_keys_message(set(body), KEYS)
        if problem:
            raise UsageError(f"{path}: {name}: {problem}")
        missing = [k for k in ("role", "speeds_rpm", "unbalances_kg") if k not in body]
        if missing:
            raise UsageError(f"{path}: {name}: missing {', '.join(missing)}")
        if body["role"] not in ROLES:
            raise UsageError(f"{path}: {name}.role must be one of {', '.join(ROLES)}, got {body['role']!r}")
        sets[str(name)] = PointSet(str(name), body["role"], str(body.get("note", "")),
                                   _numbers(path, name, "speeds_rpm", body["speeds_rpm"], *SPEED_RPM_RANGE),
                                   _numbers(path, name, "unbalances_kg", body["unbalances_kg"], 0.0, 100.0))
    return sets


def point_set(name: str, path: str | Path | None = None) -> PointSet:
    """The set ``name``; a UsageError naming the known sets otherwise."""
    sets = load_point_sets(path)
    if name not in sets:
        raise UsageError(f"--points: no point set {name!r} in {path or config_dir() / POINTS_FILE} "
                         f"(known: {', '.join(sets)})")
    return sets[name]
