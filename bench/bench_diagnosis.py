"""Speed of `hwm diagnose`: a 6-run data set of 15 s bags at 1 kHz, every candidate effect.

Generates the data set (one hidden effect, nuisance tolerances, sensor noise; ``--model-form``
adds the gap benchmark's nuisance-tier model-form differences) as contract bags in a temporary
folder, then times the diagnosis of that folder from reading the bags to the written report,
each diagnosis in its own process.  ``--baseline TREE`` also times the diagnosis of another
source tree (e.g. a git worktree of an older commit) on the same folder, alternating with this
tree's or (``--concurrent``) at the same time, and prints the ratio measured side by side.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from hwm_sim.apps.diagnosis.benchmark import DESIGNS, RAMP_S, make_case
from hwm_sim.core.batch import default_workers

# six operating points (rpm, unbalance kg, z m): three speeds, planar and off-plane unbalance
POINTS = DESIGNS["6x15"].operating_points
DURATION_S = RAMP_S + DESIGNS["6x15"].hold_s
TREE = Path(__file__).resolve().parents[1]
CHILD = """
import json, sys, time
from pathlib import Path
from hwm_sim.apps.diagnosis import diagnose
jobs = None if sys.argv[3] == "none" else int(sys.argv[3])
t0, c0 = time.perf_counter(), time.process_time()
rep = diagnose(Path(sys.argv[1]), Path(sys.argv[2]), jobs=jobs, log=lambda m: None)
v = rep["verdict"]
print(json.dumps({"seconds": time.perf_counter() - t0, "cpu_seconds": time.process_time() - c0,
                  "simulations": rep["cost"]["simulations"],
                  "effects": v["effects"], "status": v.get("status"), "before": v["heldout_gap_before"],
                  "after": v["heldout_gap_after"]}))
"""


def start(tree: Path, data: Path, out: Path, jobs) -> subprocess.Popen:
    """One diagnosis of ``data`` by the source tree ``tree``, in a fresh process started in that
    tree (``python -c`` puts the working directory ahead of PYTHONPATH)."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    return subprocess.Popen([sys.executable, "-c", CHILD, str(data), str(out), str(jobs or "none")], env=env,
                            cwd=tree, stdout=subprocess.PIPE, text=True)


def finished(proc: subprocess.Popen) -> dict:
    out, _ = proc.communicate()
    if proc.returncode:
        raise SystemExit(f"a diagnosis failed (exit {proc.returncode})")
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--jobs", type=int, default=None, help="fit threads (default: all cores)")
    ap.add_argument("--effect", default="door_gasket", help="the hidden effect")
    ap.add_argument("--model-form", action="store_true", help="the nuisance tier's model-form differences too")
    ap.add_argument("--baseline", type=Path, help="another source tree to time side by side")
    ap.add_argument("--repeat", type=int, default=1, help="alternating repeats of each tree")
    ap.add_argument("--concurrent", action="store_true",
                    help="run the trees' diagnoses at the same time (same machine load for both)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        case = Path(tmp) / "case"
        t0 = time.perf_counter()
        label = make_case(case, 0, 5, [args.effect], operating_points=POINTS, hold_s=DURATION_S - RAMP_S,
                          model_form=args.model_form)
        print(f"data set: {len(POINTS)} runs x {DURATION_S:g} s at 1 kHz, hidden {label['effects']} "
              f"{label['params']}; generated in {time.perf_counter() - t0:.1f} s", flush=True)
        trees = [("this tree", TREE)] + ([("baseline", args.baseline.resolve())] if args.baseline else [])
        times: dict[str, list[float]] = {name: [] for name, _ in trees}
        for k in range(args.repeat):
            runs = []
            # the diagnosis that runs first in a pair is slower (1.05 one way round, 0.89 the
            # other, for two trees with the same simulations), so the order alternates
            for name, tree in trees if k % 2 == 0 else trees[::-1]:
                proc = start(tree, case / "data", Path(tmp) / f"report_{name.replace(' ', '_')}_{k}", args.jobs)
                if not args.concurrent:
                    proc = finished(proc)
                runs.append((name, tree, proc))
            for i, (name, tree, proc) in enumerate(runs):
                r = proc if isinstance(proc, dict) else finished(proc)
                times[name].append(r["seconds"])
                first = ", first" if i == 0 and len(runs) > 1 and not args.concurrent else ""
                print(f"{name} ({tree}{first}): "
                      f"{r['seconds']:.1f} s wall, {r['cpu_seconds']:.1f} CPU s (all threads), "
                      f"{r['simulations']} simulations; found "
                      f"{r['effects'] or 'none'} ({r['status'] or 'no status'}), test gap {r['before']:.3g} -> "
                      f"{r['after']:.3g}", flush=True)
    print(f"machine: {default_workers()} cores (os.cpu_count {os.cpu_count()}), load average "
          f"{os.getloadavg()[0]:.1f} at the end (shared with other work)")
    if args.baseline:
        ratio = [a / b for a, b in zip(times["this tree"], times["baseline"])]
        print("ratio this tree / baseline, measured side by side: " + ", ".join(f"{x:.2f}" for x in ratio)
              + (f"; geometric mean over both orders {math.prod(ratio) ** (1 / len(ratio)):.2f}"
                 if len(ratio) > 1 else " (this tree first; --repeat 2 runs both orders)"))


if __name__ == "__main__":
    main()
