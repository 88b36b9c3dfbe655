"""Where ``hwm simulate`` (15 s) spends its CPU time, phase by phase, in one process (not a test).

    .venv/bin/python bench/profile_simulate.py [--speed-rpm 764.77] [--duration 15] [--compress zstd|none]

CPU seconds (``time.process_time``) of each phase in the order the command pays them: the
heavy third-party imports one by one, numba's first call of a cached kernel (a spring law of
one line: numba then loads its typing and lowering registries, which import scipy.linalg),
the rest of the pipeline's imports, the type store, model and rest equilibrium (the other
kernels' cache load), the run, the sensor model and the bag.  Run it twice: the first run
after a kernel change compiles.  What the interpreter itself costs before the first line
(site, the ROS wheels' re-exec) is not in it: compare ``python -c pass``.
"""
from __future__ import annotations

import time

_C0 = time.process_time()
_MARKS: list[tuple[str, float]] = []


def _mark(name: str) -> None:
    _MARKS.append((name, time.process_time()))


def main() -> int:
    import argparse
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--speed-rpm", type=float, default=764.77)
    ap.add_argument("--duration", type=float, default=15.0)
    ap.add_argument("--compress", choices=["zstd", "none"], default="zstd")
    args = ap.parse_args()
    _mark("argparse")
    import numpy  # noqa: F401
    _mark("import numpy")
    import numba  # noqa: F401
    _mark("import numba")
    from hwm_sim.core.spring_law import spring_row, spring_tension
    spring_tension(1.0, spring_row(1.0, 1.0))
    _mark("numba's first cached call (registries, scipy.linalg)")
    from hwm_sim.core.assembly import RunPlan, assemble_run
    from hwm_sim.core.config import load_config
    from hwm_sim.core.pipeline import profile_from_args
    _mark("import the rest of hwm_sim.core.pipeline")
    from hwm_msgs_py.bag import write_samples_bag
    _mark("import hwm_msgs_py.bag")
    from hwm_msgs_py.typestore import writer_typestore
    writer_typestore()
    _mark("the bag writers' type store (cached definitions)")
    cfg = load_config()
    profile = profile_from_args(cfg, args.speed_rpm)
    run = assemble_run(cfg, RunPlan(profile, profile.setpoint(args.duration), run_id="profile",
                                    start_time_ns=time.time_ns()))
    _mark("config, model, rest equilibrium (numba cache load)")
    truth = run.simulator.run(args.duration, chunk_s=max(0.5, args.duration / 50))
    _mark(f"simulate {args.duration:g} s")
    rig = run.sensors.process(truth)
    _mark("sensor model")
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        write_samples_bag(f"{tmp}/bag", truth, rig, run.run_info, compress=args.compress == "zstd")
        _mark(f"write the bag ({args.compress})")
    prev = _C0
    for name, t in _MARKS:
        print(f"  {name:58s} {t - prev:6.3f} s")
        prev = t
    print(f"  {'total CPU after the interpreter started':58s} {prev - _C0:6.3f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
