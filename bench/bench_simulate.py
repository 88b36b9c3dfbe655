"""``hwm simulate`` whole process, from process start to a complete bag, side by side in one run.

    .venv/bin/python bench/bench_simulate.py [--repeat 5] [--baseline REV | --baseline-tree DIR]
                                             [--speed-rpm 764.77] [--duration 15]

Each variant is a fresh ``python`` process (cold start) timed until it exits; each runs once
untimed first, so the numba cache is warm.  Repeats are interleaved, so load on a shared
machine hits every variant alike (run it under ``flock /tmp/hwm_bench.lock``):

* ``today``: ``hwm simulate`` of commit REV (default ``main``) from a temporary git worktree,
  or of the checkout DIR (``--baseline-tree``);
* ``rosbags``: this tree's simulation with the same messages written by a plain rosbags
  ``Writer``, one ``write()`` per message in time order (what a user of rosbags would write);
* ``ours zstd`` / ``ours none``: this tree's ``hwm simulate --compress zstd|none``, on the
  ahead-of-time kernels (hwm_sim.core.aot; built into the cache by the untimed first run);
* ``ours, JIT``: ``ours zstd`` on numba's JIT (``HWM_SIM_KERNELS=jit``), the same code otherwise:
  what the ahead-of-time build saves;
* ``numba floor``: a process that only imports numpy and numba and calls one cached kernel of
  this tree (a one-line spring law), which is what any run on the JIT pays before its first
  step (numba loads its typing and lowering registries, and they import scipy.linalg);
* ``numpy floor``: a process that only imports numpy, what every variant pays.  The floors
  write no bag.

Every bag is checked complete (metadata.yaml and the MCAP statistics agree on the message
count), and every variant must write as many messages as the others.  Prints best and median
wall time, median CPU (user + sys), bag size, and ratios of medians against ``today`` and
``rosbags``.
"""
from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import yaml
from mcap.reader import make_reader

ROOT = Path(__file__).resolve().parent.parent
FLOORS = {
    "numba floor": """
import numpy as np
from hwm_sim.core.spring_law import spring_tension
spring_tension(1.0, np.ones(8))
""",
    "numpy floor": "import numpy",
}
ROSBAGS = """
import sys, time
sys.path.insert(0, sys.argv[4])
from rosbags_baseline import rosbags_write
from hwm_msgs_py.scene import Scene
from hwm_sim.core.config import load_config
from hwm_sim.core.pipeline import offline_run, profile_from_args

out, rpm, duration = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
cfg = load_config()
run = offline_run(cfg, profile_from_args(cfg, rpm), duration, run_id="rosbags", start_time_ns=time.time_ns())
rosbags_write(out, run.truth, run.rig, run.run_info, False, Scene.from_model(cfg, run.model))
"""


def _complete(bag: Path) -> tuple[int, int]:
    """(message count, bytes) of a finished bag; raises if metadata.yaml and the MCAP disagree."""
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    (mcap,) = bag.glob("*.mcap")
    with mcap.open("rb") as f:
        stats = make_reader(f).get_summary().statistics
    if stats.message_count != meta["message_count"]:
        raise RuntimeError(f"{bag}: metadata.yaml says {meta['message_count']} messages, "
                           f"the MCAP {stats.message_count}")
    return stats.message_count, sum(p.stat().st_size for p in bag.iterdir())


def _timed(cmd: list[str], cwd: Path, env: dict[str, str]) -> tuple[float, float]:
    """(wall, cpu) seconds of one child process."""
    env = {**os.environ, **env}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--baseline", default="main", help="commit of 'today' (default main)")
    ap.add_argument("--baseline-tree", type=Path, help="checkout of 'today' (instead of a worktree of --baseline)")
    ap.add_argument("--speed-rpm", type=float, default=764.77)
    ap.add_argument("--duration", type=float, default=15.0)
    args = ap.parse_args()
    tree = args.baseline_tree.resolve() if args.baseline_tree else ROOT
    rev = subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD" if args.baseline_tree
                          else args.baseline], check=True, capture_output=True, text=True).stdout.strip()
    spin = ["--speed-rpm", str(args.speed_rpm), "--duration", str(args.duration)]
    py = sys.executable
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        old = args.baseline_tree.resolve() if args.baseline_tree else tmp / "today"
        if not args.baseline_tree:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old), rev], check=True,
                           capture_output=True)
        try:
            ours = [py, "-m", "hwm_sim.cli", "simulate", *spin]
            this = {"PYTHONPATH": str(ROOT)}
            variants: dict[str, tuple[Callable[[str], list[str]], Path, dict[str, str]]] = {
                f"today ({rev})": (lambda out: [py, "-m", "hwm_sim.cli", "simulate", "--out", out, *spin], old,
                                   {"PYTHONPATH": str(old)}),
                "rosbags Writer": (lambda out: [py, "-c", ROSBAGS, out, str(args.speed_rpm), str(args.duration),
                                                str(ROOT / "bench")], ROOT, this),
                "ours, zstd": (lambda out: [*ours, "--out", out, "--compress", "zstd"], ROOT, this),
                "ours, none": (lambda out: [*ours, "--out", out, "--compress", "none"], ROOT, this),
                "ours, JIT": (lambda out: [*ours, "--out", out, "--compress", "zstd"], ROOT,
                              {**this, "HWM_SIM_KERNELS": "jit"}),
                **{name: ((lambda out, code=code: [py, "-c", code]), ROOT, this) for name, code in FLOORS.items()},
            }
            walls: dict[str, list[float]] = {k: [] for k in variants}
            cpus: dict[str, list[float]] = {k: [] for k in variants}
            sizes: dict[str, tuple[int, int]] = {}
            for cmd, tree, env in variants.values():     # warm each tree's caches (numba's, the AOT build)
                _timed(cmd(str(tmp / "warm")), tree, env)
                shutil.rmtree(tmp / "warm", ignore_errors=True)
            for _ in range(args.repeat):
                for name, (cmd, tree, env) in variants.items():
                    bag = tmp / "bag"
                    wall, cpu = _timed(cmd(str(bag)), tree, env)
                    walls[name].append(wall)
                    cpus[name].append(cpu)
                    if name not in FLOORS:
                        sizes[name] = _complete(bag)
                        shutil.rmtree(bag)
        finally:
            if not args.baseline_tree:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)], check=False,
                               capture_output=True)
    if len({count for count, _ in sizes.values()}) != 1:
        raise SystemExit(f"the variants wrote different message counts: {sizes}")
    med = {k: statistics.median(v) for k, v in walls.items()}
    cpu = {k: statistics.median(v) for k, v in cpus.items()}
    today, plain = f"today ({rev})", "rosbags Writer"
    print(f"hwm simulate --speed-rpm {args.speed_rpm:g} --duration {args.duration:g}, whole process, "
          f"{args.repeat} interleaved runs each, {os.cpu_count()} cores, load average "
          f"{load_before:.1f} at the start, {os.getloadavg()[0]:.1f} at the end")
    for name in variants:
        written = f"{sizes[name][0]} messages, {sizes[name][1] / 1e6:5.1f} MB" if name in sizes else "no bag"
        print(f"  {name:16s} wall best {min(walls[name]):5.2f} s, median {med[name]:5.2f} s; cpu median "
              f"{cpu[name]:5.2f} s; {written}; wall {med[today] / med[name]:4.2f}x today, "
              f"{med[plain] / med[name]:4.2f}x rosbags; cpu {cpu[today] / cpu[name]:4.2f}x today")
    return 0


if __name__ == "__main__":
    sys.exit(main())
