"""Physics speed, measured side by side in one run (no figure here is typed in).

    .venv/bin/python bench/bench_physics.py [--repeat 5] [--runs 16] [--baseline TREE]

Prints, for a 15 s spin-up to 610.99 rpm with Model 1:
* the fixed-step RK4 at the configured step: wall time (best of --repeat), real-time factor,
  and its amplitude error against a converged reference (RK4 at 1/10 of the step);
* scipy solve_ivp DOP853 on the same equations (rtol 1e-8): wall time, and the ratio;
* a batch of --runs runs on 1 thread and on every core: runs per second and the speed-up;
* with ``--baseline TREE`` (e.g. a git worktree of an older commit), the RK4 run and the sensor
  chain's scans of it (noise off, as the diagnosis replays) of this tree and of that one, each in
  processes of its own that import that tree's ``hwm_sim`` (this script's imports must exist
  there), alternating, and the ratios.

``hwm simulate`` from process start to a written bag is bench/bench_simulate.py.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from hwm_sim.apps.validation import stats_of
from hwm_sim.core.batch import default_workers, run_batch
from hwm_sim.core.config import load_config
from hwm_sim.core.model import build_model
from hwm_sim.core.reference import solve_reference
from hwm_sim.core.simulator import Simulator
from hwm_sim.core.spin_profile import RPM, ExponentialSpinUp
from hwm_sim.core.steady_state import Window

DURATION, RPM_TEST = 15.0, 610.99
TREE = Path(__file__).resolve().parents[1]


def spin_up(model, profile, step: float, rate: float):
    """The 15 s run of ``model`` under ``profile`` at a fixed ``step``."""
    return Simulator(model, profile, step, rate).run(DURATION, chunk_s=DURATION)


def timed(fn, repeat):
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def child(repeat: int) -> None:
    """``--child``: the RK4 run and the sensor chain's scans of it (noise and quantisation off, as
    the diagnosis replays them) of the ``hwm_sim`` this process imports, best of ``repeat``,
    checksums of both and the tree that ``hwm_sim`` came from, as one JSON line."""
    from threadpoolctl import threadpool_limits

    import hwm_sim
    from hwm_sim.core.assembly import RunPlan, assemble_run
    from hwm_sim.core.sensors import ideal_sensors

    threadpool_limits(1, user_api="blas")   # as the diagnosis runs them; a busy machine's BLAS threads spin
    cfg = load_config()
    model = build_model(cfg)
    prof = ExponentialSpinUp(RPM_TEST * RPM, cfg.drum.spinup_tau_s)
    run = lambda: spin_up(model, prof, cfg.simulation.step_s, cfg.simulation.output_rate_hz)  # noqa: E731
    run()  # compile / load the kernels outside the timing
    t_rk4, truth = timed(run, repeat)
    scans = lambda: assemble_run(ideal_sensors(cfg), RunPlan(prof, model=model)).sensors.process(truth)  # noqa: E731
    scans()
    t_scan, rig = timed(scans, repeat)
    checksum = [float(truth.pos.sum() + truth.element_force.sum()),
                float(rig.lvdt.sum() + rig.accel.sum() + sum(v.sum() for v in rig.loadcell.values()))]
    print(json.dumps({"tree": str(Path(hwm_sim.__file__).resolve().parents[1]), "rk4": t_rk4, "scans": t_scan,
                      "checksum": checksum}))


def child_of(tree: Path, repeat: int) -> dict:
    """:func:`child` of the source tree ``tree``, in a fresh process with ``tree`` on PYTHONPATH
    (the script's own folder, bench/, comes first on its path and holds no ``hwm_sim``)."""
    proc = subprocess.run([sys.executable, __file__, "--child", "--repeat", str(repeat)],
                          env={**os.environ, "PYTHONPATH": str(tree)}, cwd=tree, capture_output=True, text=True)
    if proc.returncode:
        raise SystemExit(f"the timed run of {tree} failed:\n{proc.stderr}")
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    if Path(got["tree"]) != tree:
        raise SystemExit(f"the timed run meant for {tree} imported the hwm_sim of {got['tree']}")
    return got


def side_by_side(baseline: Path, repeat: int) -> None:
    """This tree's RK4 run and scans against ``baseline``'s, two rounds in alternating order."""
    trees = [("this tree", TREE), ("baseline", baseline.resolve())]
    ratios: dict[str, list[float]] = {"rk4": [], "scans": []}
    for k in range(2):
        got = {name: child_of(tree, repeat) for name, tree in (trees if k == 0 else trees[::-1])}
        ours, theirs = got["this tree"], got["baseline"]
        same = "same results to the bit" if ours["checksum"] == theirs["checksum"] else \
            f"checksums differ: {ours['checksum']} vs {theirs['checksum']}"
        for part in ratios:
            ratios[part].append(ours[part] / theirs[part])
        first = "this tree" if k == 0 else "baseline"
        print(f"  side by side ({first} first): RK4 this tree {ours['rk4'] * 1e3:.1f} ms, baseline "
              f"{theirs['rk4'] * 1e3:.1f} ms; scans {ours['scans'] * 1e3:.2f} ms, {theirs['scans'] * 1e3:.2f} ms; "
              f"{same} (baseline {baseline})")
    for part, r in ratios.items():
        print(f"  {part} ratio this tree / baseline: {r[0]:.2f}, {r[1]:.2f}; "
              f"geometric mean {math.sqrt(r[0] * r[1]):.2f}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--runs", type=int, default=16)
    ap.add_argument("--baseline", type=Path, help="another source tree whose RK4 run and scans to time side by side")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.repeat)
        return 0

    cfg = load_config()
    model = build_model(cfg)
    prof = ExponentialSpinUp(RPM_TEST * RPM, cfg.drum.spinup_tau_s)
    dt, rate = cfg.simulation.step_s, cfg.simulation.output_rate_hz

    def run():
        return spin_up(model, prof, dt, rate)

    run()  # compile / load the numba cache outside the timing
    t_rk4, truth = timed(run, args.repeat)
    ref = spin_up(model, prof, dt / 10, rate)
    window = Window(10.0, 15.0)
    ours, conv = stats_of(cfg, truth, window)[1], stats_of(cfg, ref, window)[1]
    err = max(abs(ours[c].amplitude / conv[c].amplitude - 1) for c in ours) * 100

    t0 = time.perf_counter()
    solve_reference(model, prof, DURATION, rate, rtol=1e-8, atol=1e-11)
    t_dop = time.perf_counter() - t0

    print(f"15 s spin-up to {RPM_TEST} rpm, Model 1, {len(model.kind)} elements, machine: {os.cpu_count()} cores")
    print(f"  RK4 step {dt * 1e3:g} ms     : {t_rk4 * 1e3:8.1f} ms  ({DURATION / t_rk4:6.0f}x real time), "
          f"amplitudes within {err:.4f}% of RK4 at {dt * 1e2:g} ms")
    print(f"  scipy DOP853 rtol 1e-8 : {t_dop * 1e3:8.1f} ms  -> RK4 is {t_dop / t_rk4:.0f}x faster than solve_ivp")

    jobs = [ExponentialSpinUp(r * RPM, cfg.drum.spinup_tau_s) for r in np.linspace(400, 1200, args.runs)]
    one = lambda p: spin_up(model, p, dt, rate)  # noqa: E731
    t1, _ = timed(lambda: run_batch(one, jobs, workers=1), 1)
    workers = default_workers()
    tn, _ = timed(lambda: run_batch(one, jobs, workers=workers), 1)
    print(f"  batch of {args.runs} runs       : 1 thread {args.runs / t1:6.1f} runs/s, {workers} threads "
          f"{args.runs / tn:6.1f} runs/s  (speed-up {t1 / tn:.2f}x)")
    if args.baseline:
        side_by_side(args.baseline, args.repeat)
    return 0


if __name__ == "__main__":
    sys.exit(main())
