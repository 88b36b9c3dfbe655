"""Where ``hwm simulate`` (15 s) spends its CPU time, phase by phase, in one process (not a test).

    .venv/bin/python bench/profile_simulate.py [--speed-rpm 764.77] [--duration 15] [--compress zstd|none]
    HWM_SIM_KERNELS=jit .venv/bin/python bench/profile_simulate.py      # the same on numba's JIT

CPU seconds (``time.process_time``) of each phase in the order ``hwm simulate`` (``cmd_simulate``)
pays them: numpy, the ``hwm`` command line (its parsers import what every subcommand's options
need), the pipeline's and the bag writer's imports, the bag writers' type store, loading the
kernels' ahead-of-time build (:mod:`hwm_sim.core.aot`; on the JIT this phase is empty and
numba's import, registries, scipy.linalg and cache load fall in the next, at the first kernel
call), config, model and rest equilibrium, then ``offline_run``'s steps one by one (the run,
the sensor model), the scene and the bag.
Run it twice: the first run after a kernel change builds.  What the interpreter itself costs
before the first line (site, the ROS wheels' re-exec) is not in it: compare ``python -c pass``.
"""
from __future__ import annotations

import time

_C0 = time.process_time()
_MARKS: list[tuple[str, float]] = []


def _mark(name: str) -> None:
    _MARKS.append((name, time.process_time()))


def main() -> int:
    import argparse
    import sys
    import tempfile
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--speed-rpm", type=float, default=764.77)
    ap.add_argument("--duration", type=float, default=15.0)
    ap.add_argument("--compress", choices=["zstd", "none"], default="zstd")
    opts = ap.parse_args()
    _mark("argparse")
    import numpy  # noqa: F401
    _mark("import numpy")
    from hwm_sim.cli import build_parser
    tmp = tempfile.TemporaryDirectory()
    args = build_parser().parse_args(["simulate", "--out", f"{tmp.name}/bag", "--speed-rpm", str(opts.speed_rpm),
                                      "--duration", str(opts.duration), "--compress", opts.compress])
    _mark("hwm's command line: import, parsers, parse")
    from hwm_msgs_py.bag import WRITE_WINDOW_BYTES, write_samples_bag
    from hwm_msgs_py.scene import Scene
    from hwm_sim.apps.args import config_from_args
    from hwm_sim.core.assembly import RunPlan, assemble_run
    from hwm_sim.core.pipeline import check_run_size, chunk_seconds, profile_from_args
    _mark("import the pipeline, the bag writer, the scene")
    from hwm_msgs_py.typestore import writer_typestore
    writer_typestore()
    _mark("the bag writers' type store (cached definitions)")
    from hwm_sim.core import aot
    kernels = "ahead-of-time build" if aot.load() is not None else "none: numba's JIT"
    _mark(f"load the kernels' {kernels}")
    cfg = config_from_args(args)
    profile = profile_from_args(cfg, args.speed_rpm, args.program)
    check_run_size(cfg, args.duration, sink_bytes=WRITE_WINDOW_BYTES)
    _mark("config, spin profile, run size check")
    # offline_run's steps one by one
    run = assemble_run(cfg, RunPlan(profile, profile.setpoint(args.duration), run_id="profile",
                                    start_time_ns=time.time_ns()))
    _mark("model, rest equilibrium (the first kernel calls)")
    run.sensors.process(run.simulator.advance(0))
    check_run_size(cfg, args.duration, sink_bytes=WRITE_WINDOW_BYTES)
    truth = run.simulator.run(args.duration, chunk_s=chunk_seconds(args.duration))
    _mark(f"simulate {args.duration:g} s")
    rig = run.sensors.process(truth)
    _mark("sensor model")
    scene = Scene.from_model(cfg, run.model)
    _mark("the scene (URDF, mounts)")
    write_samples_bag(args.out, truth, rig, run.run_info, compress=args.compress == "zstd", scene=scene)
    _mark(f"write the bag ({args.compress})")
    tmp.cleanup()
    prev = _C0
    for name, t in _MARKS:
        print(f"  {name:58s} {t - prev:6.3f} s")
        prev = t
    print(f"  {'total CPU after the interpreter started':58s} {prev - _C0:6.3f} s")
    heavy = sorted({m.split(".")[0] for m in sys.modules} & {"numba", "scipy", "llvmlite"})
    print(f"  imported: {', '.join(heavy) or 'neither numba nor scipy'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
