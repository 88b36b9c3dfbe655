"""Closed-loop speed, measured side by side in one run (no figure here is typed in).

    .venv/bin/python bench/bench_control.py [--duration 20] [--repeat 3] [--baseline-src DIR] [--study]

For every built-in controller, one spin-up to 1000 rpm with 0.62 kg on Model 1 at 500 Hz
control (the control study's setting), wall time per simulated second (best of --repeat):
* ``compiled``: the closed loop of a built-in law, one compiled call (what the study uses);
* ``python``: the same law wrapped in a plain-Python controller, i.e. the loop a plugin law
  gets (Python between the periods);
* ``baseline`` (with ``--baseline-src DIR``, a checkout of an older commit): that commit's
  ``closed_loop_run`` in a subprocess with ``DIR`` first on the path, same runs.
The target is <= 0.02 s per simulated second (50x real time).  ``--study`` also times
``hwm study control --cabinet rigid`` with the six controllers above (48 runs x 20 s) and the
same on both cabinets (96 runs) end to end in a subprocess, and with ``--baseline-src`` the
baseline's ``hwm study control`` (its default: the same 48 runs) too.  On a shared machine the figures
move with the load: compare the columns of one run, not runs of different days.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

from hwm_sim.core.config import load_config
from hwm_sim.core.control import Controller, load_controller
from hwm_sim.core.control.closed_loop import closed_loop_run
from hwm_sim.core.spin_profile import RPM, ExponentialSpinUp

# the study's controllers before issue 13, which the baseline commits also have
CONTROLLERS = ("passive", "skyhook_onoff", "skyhook_continuous", "groundhook", "speed_scheduled", "lqr_clipped")
# every built-in law, timed in the closed loop (a baseline without one leaves its column empty)
LOOP_CONTROLLERS = (*CONTROLLERS, "adaptive_scheduled")
SPEED_RPM, RATE_HZ = 1000.0, 500.0

# run in the baseline's interpreter: prints {controller: best wall per simulated s}
BASELINE = """
import json, sys, time
from hwm_sim.core.config import load_config
from hwm_sim.core.control.closed_loop import closed_loop_run
from hwm_sim.core.spin_profile import RPM, ExponentialSpinUp
cfg = load_config()
duration, repeat, names = float(sys.argv[1]), int(sys.argv[2]), sys.argv[3].split(",")
speed_rpm, rate_hz = float(sys.argv[4]), float(sys.argv[5])
out = {}
for name in names:
    prof = ExponentialSpinUp(speed_rpm * RPM, cfg.drum.spinup_tau_s)
    closed_loop_run(cfg, prof, 0.2, name, control_rate_hz=rate_hz)     # JIT and caches warm
    out[name] = min(closed_loop_run(cfg, prof, duration, name, control_rate_hz=rate_hz).cost_per_sim_s
                    for _ in range(repeat))
print(json.dumps(out))
"""


class PythonWrapper(Controller):
    """A built-in law behind a plain-Python controller: the closed loop's plugin path."""

    def __init__(self, inner: Controller):
        super().__init__(inner.dampers, inner.run_info)
        self.inner = inner

    def update(self, rig):
        return self.inner.update(rig)


def best_cost(run, repeat: int) -> float:
    return min(run().cost_per_sim_s for _ in range(repeat))


def in_tree(src: str | None) -> dict:
    """subprocess arguments that import hwm_sim from ``src`` (None: this interpreter's own)."""
    if not src:
        return {}
    # the working directory comes first on sys.path for `python -c` and `-m`: run inside src
    return {"env": {**os.environ, "PYTHONPATH": src}, "cwd": src}


def study_wall(src: str | None, extra: list[str]) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        # a folder that does not exist yet: the study refuses to write into one that does
        out = os.path.join(tmp, "study")
        subprocess.run([sys.executable, "-m", "hwm_sim.cli", "study", "control", "--out", out, *extra], check=True,
                       stdout=subprocess.DEVNULL, **in_tree(src))
        return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline-src", help="source tree of the commit to compare with (e.g. a git worktree)")
    ap.add_argument("--study", action="store_true", help="also time `hwm study control` end to end")
    args = ap.parse_args()
    cfg = load_config()
    prof = ExponentialSpinUp(SPEED_RPM * RPM, cfg.drum.spinup_tau_s)
    dampers = [e.name for e in cfg.dampers.elements]
    baseline = {}
    if args.baseline_src:
        argv = [str(args.duration), str(args.repeat), ",".join(CONTROLLERS), str(SPEED_RPM), str(RATE_HZ)]
        done = subprocess.run([sys.executable, "-c", BASELINE, *argv], check=True, capture_output=True, text=True,
                              **in_tree(args.baseline_src))
        baseline = json.loads(done.stdout.strip().splitlines()[-1])
    print(f"closed loop, {SPEED_RPM:g} rpm spin-up, {args.duration:g} s simulated, control {RATE_HZ:g} Hz, "
          f"best of {args.repeat}; wall s per simulated s (lower is better), target <= 0.02")
    print(f"{'controller':20s} {'compiled':>9s} {'python':>9s} {'python/compiled':>16s}"
          + (f" {'baseline':>9s} {'baseline/compiled':>18s}" if baseline else ""))
    for name in LOOP_CONTROLLERS:
        closed_loop_run(cfg, prof, 0.2, name, control_rate_hz=RATE_HZ)       # JIT and caches warm
        compiled = best_cost(lambda n=name: closed_loop_run(cfg, prof, args.duration, n, control_rate_hz=RATE_HZ),
                             args.repeat)
        python = best_cost(lambda n=name: closed_loop_run(
            cfg, prof, args.duration, PythonWrapper(load_controller(n)(dampers, {"layout": cfg.dampers.layout})),
            control_rate_hz=RATE_HZ), args.repeat)
        line = f"{name:20s} {compiled:9.4f} {python:9.4f} {python / compiled:16.1f}"
        if name in baseline:
            line += f" {baseline[name]:9.4f} {baseline[name] / compiled:18.1f}"
        print(line + ("" if compiled <= 0.02 else "   (above target)"))
    if args.study:
        # the previous default set of controllers, so that the baseline runs the same 48 runs
        same = ["--controllers", ",".join(CONTROLLERS)]
        new = study_wall(None, ["--cabinet", "rigid", *same])
        print(f"hwm study control --cabinet rigid (48 runs x 20 s), whole process: {new:.1f} s")
        both = study_wall(None, same)
        print(f"hwm study control, both cabinets (96 runs x 20 s), whole process: {both:.1f} s")
        if args.baseline_src:
            old = study_wall(args.baseline_src, [])
            print(f"baseline hwm study control (48 runs x 20 s), whole process: {old:.1f} s; "
                  f"ratio {old / new:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
