"""The parameters of the nodes (sim_node, sensor_bridge, control_node, recorder, player): the
one place their names, defaults, ranges and descriptions are written.

The nodes declare from these tables (:func:`hwm_bridge.common.declare_all`); docs/ros.md's
parameter tables and config/ros_params.yaml are generated from them
(``python -m hwm_bridge.params --write``) and a test fails when either is out of date.  A
default that is a :class:`FromConfig` is the machine config's value (config/lg_wd8990tds.yaml
is the single source of the machine), so it appears in neither generated file as a number.
"""
from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from hwm_sim.core.model import DOF_MASKS

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs" / "ros.md"
PARAMS_FILE = REPO / "config" / "ros_params.yaml"


@dataclass(frozen=True)
class FromConfig:
    """A default read from the machine config: ``path`` is the attribute path in it."""

    path: str
    kind: type = float

    def value(self, cfg) -> object:
        """The default for this machine config."""
        obj = cfg
        for part in self.path.split("."):
            obj = getattr(obj, part)
        return self.kind(obj)


@dataclass(frozen=True)
class Param:
    """One ROS parameter: ``run_time`` ones may be set while the node runs, the rest are read-only."""

    name: str
    default: object
    description: str
    lo: float | None = None
    hi: float | None = None
    run_time: bool = False
    choices: tuple[str, ...] | None = None

    def default_for(self, cfg) -> object:
        """The declared default (the config's value for a :class:`FromConfig`)."""
        return self.default.value(cfg) if isinstance(self.default, FromConfig) else self.default


_CONFIG_FILE = Param("config_file", "", "machine config YAML ('' = the packaged config/lg_wd8990tds.yaml)")
_MODEL = Param("model", FromConfig("simulation.model", str), "suspension model", choices=tuple(DOF_MASKS))
_TICK = "wall-clock ticks per second"
_WAIT = "wait_for_subscribers"
_WAIT_TIMEOUT = Param("wait_timeout_s", 10.0, "give up waiting for subscribers after this long (wall, s)",
                      0.0, 3600.0)

SIM_NODE = (
    _CONFIG_FILE,
    _MODEL,
    Param("step_s", FromConfig("simulation.step_s"), "fixed RK4 step (s)", 1e-6, 0.01),
    Param("publish_rate_hz", FromConfig("simulation.output_rate_hz"),
          "truth samples per simulated second, each published with its own stamp", 1.0, 20000.0),
    Param("tick_rate_hz", 100.0, f"{_TICK}, each advancing one or more batches of "
          "publish_rate_hz / tick_rate_hz samples", 1.0, 1000.0),
    Param("start_time_ns", 0, "epoch of the sim clock, ns since 1970 (0 = the wall clock at start); stamps and "
          "/clock read it plus sim time, the physics starts at t = 0; give sensor_bridge the same", 0, 2**62),
    Param("real_time_factor", 1.0, "simulated seconds per wall second; 0 = as fast as the lossless "
          "consumers take it", 0.0, 1000.0, run_time=True),
    Param("speed_rpm", FromConfig("drum.speed_rpm"), "spin-up target when no programme_file is set (rpm)",
          0.0, 3000.0, run_time=True),
    Param("spinup_tau_s", FromConfig("drum.spinup_tau_s"), "time constant of the spin-up to speed_rpm, "
          "thesis eq. 2.28 (s)", 0.01, 100.0, run_time=True),
    Param("programme_file", "", "spin programme YAML ('' = spin-up to speed_rpm); refused with the file's "
          "error if it does not load", run_time=True),
    Param("autostart", True, "start the spin programme at t = 0 (else wait for ~/start)"),
    Param("stop_ramp_s", 5.0, "ramp-down time of ~/stop (s)", 0.01, 600.0, run_time=True),
    Param("duration_s", 0.0, "stop stepping at this sim time (s); 0 = run on", 0.0, 1e7, run_time=True),
    Param("command_timeout_s", 0.5, "sim time without a damper command after which the dampers fall back "
          "to passive (s)", 0.001, 60.0, run_time=True),
    Param("stability_rate_hz", 10.0, "cabinet stability diagnostics per simulated second (each holds the "
          "minimum margins since the last)", 0.1, 1000.0),
    Param(_WAIT, 0, "before the first step, wait until every truth topic has this many subscribers (one of "
          "/hwm_sim/truth_bundle counts for each)", 0, 100),
    Param("wait_for_controller", False, "before the first step, also wait for a first damper command (control_node "
          "sends an opening one, all passive, once its wait_for_subscribers listen), so the loop is closed from t = 0"),
    replace(_WAIT_TIMEOUT, run_time=True, description="give up waiting for subscribers and a controller after "
            "this long (wall, s)"),
)

SENSOR_BRIDGE = (
    _CONFIG_FILE,
    Param("model", _MODEL.default, "model sim_node runs (for the rest forces the loadcells are tared at)",
          choices=_MODEL.choices),
    Param("seed", FromConfig("sensors.seed", int), "sensor noise / gain-error seed", 0, 2**31 - 1),
    Param("truth_rate_hz", FromConfig("simulation.output_rate_hz"), "sim_node's publish_rate_hz", 1.0, 20000.0),
    Param("run_id", "sim", "run_info.run_id"),
    Param("speed_setpoint_rpm", FromConfig("drum.speed_rpm"), "run_info.speed_setpoint_rad_s, in rpm",
          0.0, 3000.0),
    Param("notes", "", "run_info.notes ('' = which model made the data)"),
    Param("start_time_ns", 0, "run_info.start_time_ns: sim_node's start_time_ns (0 = the wall clock at start); "
          "rig stamps equal the truth stamps either way", 0, 2**62),
    Param("tick_rate_hz", 100.0, f"{_TICK}: arrived truth is processed", 1.0, 1000.0),
    Param(_WAIT, 0, "hold rig data back until every rig topic has this many subscribers (one of "
          "/hwm_sim/rig_bundle counts for each)", 0, 100),
    _WAIT_TIMEOUT,
)

CONTROL_NODE = (
    Param("controller", "passive", "damper controller (an entry point of hwm_sim.controllers; "
          "<controller>.<key> are its tunables)", run_time=True),
    Param("tick_rate_hz", 100.0, f"{_TICK}: arrived scans are processed", 1.0, 1000.0),
    Param(_WAIT, 0, "hold the opening damper command (and the scans after it) back until /hwm/dampers/command "
          "has this many subscribers (sim_node, a recorder)", 0, 100),
    _WAIT_TIMEOUT,
)

RECORDER = (
    Param("bag_path", "", "bag directory to create; must not exist, its parent must be writable "
          "('' = hwm_<date>_<time> in the working directory)"),
    Param("report_path", "", "the bag's path as the logs, the status and the report name it, when bag_path is a "
          "staging folder renamed once the recorder is done (hwm run sets it to --out; '' = bag_path)"),
    Param("topics", "", "comma-separated topics to record ('' = every topic under prefixes)"),
    Param("prefixes", "/hwm/,/rig/,/clock,/tf,/robot_description", "comma-separated topic prefixes recorded "
          "when topics is ''"),
    Param("depth", 0, "subscription history: 0 = keep-all, else keep-last depth (>= 100, the contract's "
          "minimum)", 0, 1000000),
    Param("max_file_size_mb", 0.0, "start a new file after this many MB (0 = no limit)", 0.0, 1e6),
    Param("max_file_duration_s", 10.0, "start a new file after this much log time (0 = no limit)", 0.0, 1e7),
    Param("run_info_timeout_s", 5.0, "open the bag this long (wall) after run_info or data arrived when the "
          "other has not", 0.0, 3600.0),
    _CONFIG_FILE,
    Param("compress", False, "zstd-compress MCAP chunks (hwm run sets it from --compress, default zstd)"),
    Param("tick_rate_hz", 100.0, f"{_TICK}: queues are drained", 1.0, 1000.0),
)

PLAYER = (
    Param("bag_path", "", "bag directory to replay"),
    Param("rate", 1.0, "replay speed factor", 0.001, 1000.0, run_time=True),
    Param("loop", False, "start over at the end (the clock jumps back)", run_time=True),
    Param("start_offset_s", 0.0, "skip this much of the bag's start (s)", 0.0, 1e7),
    Param("publish_clock", True, "publish /clock from the bag's log time"),
    Param("topics", "", "comma-separated topics to replay ('' = all)"),
    Param(_WAIT, 0, "wait until every topic has this many subscribers before starting", 0, 100),
    _WAIT_TIMEOUT,
    Param("exit_when_done", True, "shut down after the last message"),
    Param("tick_rate_hz", 100.0, f"{_TICK}: a batch of due messages is published", 1.0, 1000.0),
)

NODES = {"sim_node": SIM_NODE, "sensor_bridge": SENSOR_BRIDGE, "control_node": CONTROL_NODE,
         "recorder": RECORDER, "player": PLAYER}
# nodes that follow /clock (sim_node owns time and never does)
SIM_TIME_NODES = ("sensor_bridge", "control_node", "recorder")


def _text(value: object) -> str:
    if isinstance(value, FromConfig):
        return f"config `{value.path}`"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f"`{value!r}`" if value == "" else f"`{value}`"
    return repr(value)


def _range(p: Param) -> str:
    if p.choices:
        return " \\| ".join(p.choices)
    if p.lo is None and p.hi is None:
        return ""
    return f"{p.lo:g} .. {p.hi:g}"


def markdown_table(params: Sequence[Param]) -> str:
    """The parameter table of one node for docs/ros.md."""
    lines = ["| parameter | default | range | run time | meaning |", "|---|---|---|---|---|"]
    for p in params:
        meaning = p.description.replace("|", "\\|")
        lines.append(f"| `{p.name}` | {_text(p.default)} | {_range(p)} | {'yes' if p.run_time else 'no'} | "
                     f"{meaning} |")
    return "\n".join(lines)


def _yaml_scalar(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '""' if value == "" else value
    return repr(value)


def params_yaml() -> str:
    """config/ros_params.yaml: every node's literal defaults (the config's as comments)."""
    out = ["# ROS 2 parameters of the hwm_sim nodes, with their defaults: start a node with",
           "#   sim_node --ros-args --params-file config/ros_params.yaml",
           "# GENERATED from hwm_bridge/params.py by `python -m hwm_bridge.params --write`: edit the defaults",
           "# there.  Defaults that come from the machine config (config/lg_wd8990tds.yaml, or config_file)",
           "# are listed as comments; set them here only to override the config.",
           '# "/**/" makes each section apply in any namespace (launch argument namespace:=...).',
           "# use_sim_time: every node but sim_node follows /clock; sim_node owns it and never uses sim time."]
    for node, params in NODES.items():
        out += [f"/**/{node}:", "  ros__parameters:"]
        if node in SIM_TIME_NODES:
            out.append("    use_sim_time: true")
        for p in params:
            if isinstance(p.default, FromConfig):
                out.append(f"    # {p.name}: from config {p.default.path}")
            else:
                out.append(f"    {p.name}: {_yaml_scalar(p.default)}")
        out.append("")
    return "\n".join(out)


_TABLE = re.compile(r"(<!-- params: (\w+) -->\n)(.*?)(<!-- /params -->)", re.S)


def generated(docs: str) -> tuple[str, str]:
    """(docs/ros.md with its parameter tables brought up to date, config/ros_params.yaml)."""
    return _TABLE.sub(lambda m: m.group(1) + markdown_table(NODES[m.group(2)]) + "\n" + m.group(4), docs), \
        params_yaml()


def main(argv: Sequence[str] | None = None) -> int:
    """``--write`` regenerates the files, ``--check`` (default) exits 1 if one is out of date."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="rewrite docs/ros.md and config/ros_params.yaml")
    args = ap.parse_args(argv)
    docs, yml = generated(DOCS.read_text())
    stale = [p for p, text in ((DOCS, docs), (PARAMS_FILE, yml)) if p.read_text() != text]
    if args.write:
        for path, text in ((DOCS, docs), (PARAMS_FILE, yml)):
            tmp = path.with_suffix(path.suffix + ".tmp")
            tmp.write_text(text)
            tmp.replace(path)
        return 0
    for p in stale:
        print(f"{p} is out of date: run python -m hwm_bridge.params --write", file=sys.stderr)
    return 1 if stale else 0


if __name__ == "__main__":
    raise SystemExit(main())
