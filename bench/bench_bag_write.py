"""Bag writer throughput on a synthetic 15 s run, side by side in one run (not a test).

    .venv/bin/python bench/bench_bag_write.py [--seconds 15] [--repeat 5]

The same messages (21 per-sample topics at 1 kHz, /tf among them, and the latched ones) are
written by ``write_samples_bag`` with and without zstd chunks, and by a plain rosbags ``Writer``
(one ``write()`` per message, time order) with and without zstd chunks; each writer makes its
CDR rows with the same converters in every run, and the bags' message counts must agree.
Prints, per writer, the best and median wall time of --repeat runs, CPU time, messages per
second and file size, then ``read_rig_bag`` on our bag.  Run it under ``flock /tmp/hwm_bench.lock`` on a shared machine.
"""
from __future__ import annotations

import argparse
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))  # the synthetic fixtures
from msgs_fixtures import make_rig, make_run_info, make_truth
from rosbags_baseline import rosbags_write  # bench/ is the script's own folder

from hwm_msgs_py.bag import write_samples_bag
from hwm_msgs_py.rig_reader import read_rig_bag


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=15.0)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    n = int(args.seconds * 1000)
    info = make_run_info()
    truth, rig = make_truth(n), make_rig(n, run_info=info)
    writers = {
        "ours, none": lambda p: write_samples_bag(p, truth, rig, info, compress=False),
        "ours, zstd": lambda p: write_samples_bag(p, truth, rig, info, compress=True),
        "rosbags Writer, none": lambda p: rosbags_write(p, truth, rig, info, False),
        "rosbags Writer, zstd": lambda p: rosbags_write(p, truth, rig, info, True),
    }
    walls: dict[str, list[float]] = {k: [] for k in writers}
    cpus: dict[str, list[float]] = {k: [] for k in writers}
    sizes: dict[str, int] = {}
    counts: dict[str, int] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for write in writers.values():            # first use: type store, layouts, imports
            write(Path(tmp) / "warm")
            shutil.rmtree(Path(tmp) / "warm")
        for _ in range(args.repeat):              # interleaved, so load on the machine hits all alike
            for name, write in writers.items():
                path = Path(tmp) / "bag"
                w, c = time.perf_counter(), time.process_time()
                write(path)
                walls[name].append(time.perf_counter() - w)
                cpus[name].append(time.process_time() - c)
                sizes[name] = sum(f.stat().st_size for f in path.iterdir())
                counts[name] = yaml.safe_load((path / "metadata.yaml").read_text())[
                    "rosbag2_bagfile_information"]["message_count"]
                if name == "ours, zstd":
                    t0 = time.perf_counter()
                    read_rig_bag(path)
                    t_read = time.perf_counter() - t0
                shutil.rmtree(path)
    if len(set(counts.values())) != 1:
        raise SystemExit(f"the writers wrote different message counts: {counts}")
    count = counts["ours, zstd"]
    print(f"{args.seconds:g} s synthetic run: {count} messages; best / median of {args.repeat}, interleaved")
    base = statistics.median(walls["rosbags Writer, none"])
    for name in writers:
        best, med, cpu = min(walls[name]), statistics.median(walls[name]), statistics.median(cpus[name])
        print(f"  {name:22s} wall {best:6.3f} / {med:6.3f} s  cpu {cpu:6.3f} s  {count / best / 1e6:5.2f} M msg/s "
              f"(best wall)  {sizes[name] / 1e6:6.1f} MB  {base / med:5.1f}x rosbags none (median)")
    print(f"  read_rig_bag of our zstd bag: {t_read:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
