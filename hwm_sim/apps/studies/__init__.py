"""Thesis chapter 4 studies and the semi-active control evaluation: ``hwm study NAME --out DIR``.

Each study runs its batch on all cores, prints its table and writes ``DIR/results.json``
(a list of rows, every figure of the table and more), ``DIR/report.md`` and plots.
"""
from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from hwm_sim.apps.args import config_from_args
from hwm_sim.apps.errors import UsageError
from hwm_sim.apps.studies.choices import CABINETS, DEFAULT_CONTROLLERS, STUDY_NAMES
from hwm_sim.apps.studies.points import point_set
from hwm_sim.core.arguments import DURATION_S, JOBS, SPEED_RPM, number
from hwm_sim.core.config import ConfigError
from hwm_sim.core.outputs import StagedOutput


def _study(name: str):
    """The study function of ``name``, imported only when a study runs (off the CLI's start-up)."""
    if name == "control":
        from hwm_sim.apps.studies.control import control_study
        return control_study
    from hwm_sim.apps.studies import suspension
    return {"dampers": suspension.dampers_study, "layouts": suspension.layouts_study,
            "springs": suspension.springs_study}[name]


def _floats(flag: str, text: str, parse) -> tuple[float, ...]:
    try:
        return tuple(parse(v) for v in text.split(","))
    except argparse.ArgumentTypeError as exc:
        raise UsageError(f"{flag}: {exc} (in {text!r}; expected comma-separated numbers)") from None


def cmd_study(args) -> int:
    try:
        return _run_study(args, config_from_args(args))
    except ConfigError:
        raise
    except ValueError as exc:      # the studies' own checks of their arguments (names, ranges)
        raise UsageError(str(exc)) from None


def _run_study(args, cfg) -> int:
    from hwm_sim.core.pipeline import check_run_size

    kwargs = _study_kwargs(args)
    if "duration_s" in kwargs:
        check_run_size(cfg, kwargs["duration_s"])
    command = "hwm " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:2] == ["study"] else \
        f"hwm study {args.name} --out {args.out}"
    out = Path(args.out)
    with StagedOutput(out, force=args.force) as path:
        _, table, notes = _study(args.name)(cfg, path, command, **kwargs)
    print(table)
    for line in notes:
        if line:
            print(line)
    print(f"wrote {out / 'results.json'}, {out / 'report.md'} and plots")
    return 0


def _study_kwargs(args) -> dict:
    """The study function's keyword arguments, checked before any output or run."""
    kwargs = {"workers": args.workers}
    if args.cabinet:
        cabinets = tuple(args.cabinet.split(","))
        if any(c not in CABINETS for c in cabinets) or len(set(cabinets)) != len(cabinets):
            raise UsageError(f"--cabinet: expected {' or '.join(CABINETS)} (comma-separated), got {args.cabinet!r}")
        kwargs["cabinets"] = cabinets
    if args.duration is not None:
        kwargs["duration_s"] = args.duration
    if args.window is not None:
        kwargs["window_s"] = args.window
    if args.speeds:
        kwargs["speeds"] = _floats("--speeds", args.speeds, SPEED_RPM)
    if args.name == "control":
        if args.points:
            if args.speeds or args.unbalances:
                raise UsageError("--points names the speeds and unbalances: give it without --speeds/--unbalances")
            points = point_set(args.points)
            kwargs.update(speeds=points.speeds_rpm, unbalances=points.unbalances_kg,
                          points=f"{points.name} ({points.role}: {points.note})")
        if args.unbalances:
            kwargs["unbalances"] = _floats("--unbalances", args.unbalances, number(0.0, unit="kg"))
        if args.controllers:
            kwargs["controllers"] = tuple(args.controllers.split(","))
        if args.control_rate is not None:
            kwargs["control_rate_hz"] = args.control_rate
    else:
        for flag in ("unbalances", "controllers", "control_rate", "points"):
            if getattr(args, flag) is not None:
                raise UsageError(f"--{flag.replace('_', '-')} applies to `hwm study control` only")
    if "window_s" in kwargs and "duration_s" in kwargs and kwargs["window_s"] >= kwargs["duration_s"]:
        raise UsageError(f"--window ({kwargs['window_s']} s) must be shorter than "
                         f"--duration ({kwargs['duration_s']} s)")
    return kwargs


def add_study_parser(sub) -> None:
    s = sub.add_parser("study", help="thesis ch. 4 studies and the semi-active control evaluation")
    s.add_argument("name", choices=STUDY_NAMES)
    s.add_argument("--out", required=True, help="folder for results.json, report.md and plots")
    s.add_argument("--config", help="machine config YAML (default: config/lg_wd8990tds.yaml)")
    s.add_argument("--layout", help="damper layout of every run (control, dampers, springs)")
    s.add_argument("--unbalance-kg", type=number(0.0, unit="kg"), help="unbalance of the passive studies")
    s.add_argument("--speeds", help="comma-separated spin speeds, rpm")
    s.add_argument("--duration", type=DURATION_S, help="simulated seconds per run")
    s.add_argument("--window", type=DURATION_S, help="steady window: the last WINDOW seconds of each run")
    s.add_argument("--workers", type=JOBS, help="threads (default: all cores)")
    s.add_argument("--cabinet", help="rigid, compliant or rigid,compliant (default: both, side by side)")
    s.add_argument("--unbalances", help="control: comma-separated unbalance masses, kg (default 0.62,1.0)")
    s.add_argument("--points", help="control: a named set of speeds x unbalances of config/control_points.yaml "
                   "(e.g. study, heldout_fresh)")
    s.add_argument("--controllers", help=f"control: comma-separated (default {','.join(DEFAULT_CONTROLLERS)})")
    s.add_argument("--control-rate", type=number(0.0, 1e5, lo_open=True, unit="Hz"),
                   help="control: controller rate, Hz (default 500)")
    s.add_argument("--force", action="store_true", help="replace --out if it is a study hwm wrote")
    s.set_defaults(func=cmd_study)
