"""``hwm``: the command line of hwm_sim (simulate, summary, validate, diagnose, gap-benchmark,
import, and the ROS bringup)."""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import sys
import time
from pathlib import Path

from hwm_sim.apps.args import config_from_args
from hwm_sim.apps.errors import UsageError
from hwm_sim.core.arguments import DURATION_S, JOBS, SEED, SPEED_RPM, Parser, integer, number
from hwm_sim.core.errors import HwmError, Terminated, raise_terminated
from hwm_sim.core.outputs import StagedOutput


def _log(msg: str) -> None:
    print(msg, file=sys.stderr)


def cmd_simulate(args) -> int:
    from hwm_msgs_py.bag import WRITE_WINDOW_BYTES, write_samples_bag
    from hwm_msgs_py.scene import Scene
    from hwm_sim.core.pipeline import check_run_size, offline_run, profile_from_args
    from hwm_sim.core.progress import Progress

    cfg = config_from_args(args)
    profile = profile_from_args(cfg, args.speed_rpm, args.program)
    duration = cfg.simulation.duration_s if args.duration is None else args.duration
    check_run_size(cfg, duration, sink_bytes=WRITE_WINDOW_BYTES)   # before any file: 1e9 s is refused at once
    out = Path(args.out)
    with StagedOutput(out, force=args.force) as path:
        t0 = time.perf_counter()
        # stamps count from the wall-clock start of the run, as a rig's would (run_info start_time_ns)
        result = offline_run(cfg, profile, duration, model=args.model, run_id=args.run_id or out.name,
                             progress=Progress(f"simulating {duration:g} s"), start_time_ns=time.time_ns(),
                             sink_bytes=WRITE_WINDOW_BYTES)
        t_sim = time.perf_counter() - t0
        write_samples_bag(path, result.truth, result.rig, result.run_info, compress=args.compress == "zstd",
                          scene=Scene.from_model(cfg, result.model), progress=Progress("writing bag"))
    eq = result.model.equilibrium
    print(f"wrote {out} ({len(result.truth)} truth samples, {len(result.rig)} DAQ scans, "
          f"model {result.model.name}, layout {cfg.dampers.layout}); "
          f"simulated in {t_sim:.2f} s, total {time.perf_counter() - t0:.2f} s")
    if max(map(abs, eq["offset_m"] + eq["rotation_rad"])) > 0:
        print(f"note: configured geometry is not balanced at rest; equilibrium offset "
              f"{[round(v * 1e3, 4) for v in eq['offset_m']]} mm, rotation "
              f"{[round(v * 1e3, 4) for v in eq['rotation_rad']]} mrad (frame origin moved there)")
    return 0


def cmd_build_kernels(args) -> int:
    from hwm_sim.core.aot import retry_build

    print(f"ahead-of-time kernels: {retry_build(log=_log)}")
    return 0


def cmd_summary(args) -> int:
    from hwm_msgs_py.rig_reader import read_rig_bag

    with (StagedOutput(args.plot, force=args.force, flag="--plot", inputs=[args.bag]) if args.plot
          else contextlib.nullcontext()) as plot_dir:
        plots = _summary(args, read_rig_bag(args.bag), plot_dir)
    if plots:
        print("plots: " + ", ".join(str(Path(args.plot) / n) for n in plots),
              file=sys.stderr if args.json else sys.stdout)
    return 0


def _summary(args, rig, plot_dir: Path | None) -> list[str]:
    """Prints the statistics; returns the names of the plots written into ``plot_dir``."""
    from hwm_sim.core.runup import run_up
    from hwm_sim.core.spin_profile import RPM
    from hwm_sim.core.steady_state import Window, WindowError, format_table, steady_state

    try:
        window, stats = steady_state(rig, Window(*args.window) if args.window else None)
    except WindowError as exc:
        raise UsageError(f"--window: {args.bag}: {exc}") from None
    ru = run_up(rig.lvdt, rig.drum_angle, rig.drum_speed)
    if args.json:
        print(json.dumps({
            "bag": str(args.bag), "run_id": rig.run_info.get("run_id"),
            "window_s": [window.start_s, window.end_s],
            "channels": {s.channel: {"max": s.max, "min": s.min, "amplitude": s.amplitude, "unit": s.unit}
                         for s in stats},
            "runup": {"peak_m": {"x": ru.peak_m[0], "y": ru.peak_m[1]},
                      "peak_speed_rad_s": {"x": ru.peak_speed_rad_s[0], "y": ru.peak_speed_rad_s[1]}},
        }, indent=2))
    else:
        info = rig.run_info
        print(f"{args.bag}: run {info.get('run_id')!r}, layout {info.get('layout')}, "
              f"{len(rig)} scans over {rig.t[-1]:.2f} s, final drum speed {rig.drum_speed[-1] / RPM:.1f} rpm")
        print(format_table(stats, window))
        print(f"run-up peak: x {ru.peak_m[0] * 1e3:.3f} mm at {ru.peak_speed_rad_s[0] / RPM:.0f} rpm, "
              f"y {ru.peak_m[1] * 1e3:.3f} mm at {ru.peak_speed_rad_s[1] / RPM:.0f} rpm")
    if plot_dir is None:
        return []
    from hwm_sim.apps.plots import plot_run
    return [p.name for p in plot_run(rig, plot_dir, window, title=f"{rig.run_info.get('run_id')}")]


def cmd_validate(args) -> int:
    from hwm_sim.apps.validation import check_validation_target, write_validation
    check_validation_target(Path(args.out))
    path = write_validation(Path(args.out), config=args.config, quick=args.quick)
    print(f"wrote {path}")
    return 0


def _ids(text: str | None) -> list[str] | None:
    return [t.strip() for t in text.split(",") if t.strip()] if text else None


def cmd_diagnose(args) -> int:
    from hwm_sim.apps.diagnosis import diagnose

    out = Path(args.out)
    with StagedOutput(out, force=args.force, inputs=[args.dataset]) as path:
        rep = diagnose(args.dataset, path, config=args.config, jobs=args.jobs, effects=_ids(args.effects),
                       heldout=_ids(args.heldout), scheduler=args.scheduler, plots=not args.no_plots, log=_log)
    v = rep["verdict"]
    print(f"verdict: {v['status']}; effects: {', '.join(v['effects']) or 'none significant'}"
          + (f" (ambiguous with {', '.join(v['ambiguous_with'])})" if v["ambiguous_with"] else "")
          + f"; test-run gap {v['heldout_gap_before']:.3g} -> {v['heldout_gap_after']:.3g} "
            f"(recalibrated only {v['heldout_gap_recalibrated_only']:.3g}); report in {out}/report.md")
    return 0


def cmd_gap_benchmark(args) -> int:
    from hwm_sim.apps.diagnosis.benchmark import TIERS, run_benchmark

    out = Path(args.out)
    if args.resume and args.force:
        raise UsageError("--resume and --force contradict each other (--force wipes what --resume keeps)")
    tiers = _ids(args.tier) or list(TIERS)
    if args.score_only and not all((out / t / "results.jsonl").exists() for t in tiers):
        raise UsageError(f"--score-only: {out} has no <tier>/results.jsonl for every tier asked ({', '.join(tiers)}); "
                         "run the benchmark first")

    def run(path: Path) -> dict:
        return run_benchmark(args.cases, args.seed, path, tiers, jobs=args.jobs or 1, config=args.config,
                             keep_data=args.keep_data, scheduler=args.scheduler,
                             log=lambda msg: print(msg, flush=True), shown_out=out, score_only=args.score_only,
                             **({"design": args.design} if args.design else {}))
    if (args.resume or args.score_only) and any((out / t / "results.jsonl").exists() for t in tiers):
        bench = run(out)            # --resume appends to the run it continues, in place
    else:
        # an interrupted run is kept (marked incomplete) so that --resume can continue it
        with StagedOutput(out, force=args.force, keep_partial=True, log=_log) as path:
            bench = run(path)
    keys = ("cases", "planned_cases", "top1_single_effect", "exact_set", "null_claim_rate", "spurious_second_rate",
            "median_test_shrink", "wrong_explained_rate", "parameter_coverage")
    for tier, b in bench.items():
        print(json.dumps({"tier": tier, **{k: b[k] for k in keys}}))
        if b["top1_by_effect_to_model_form"]:
            print(f"{tier}: top-1 by hidden effect size / unexpressed model-form size: " + "; ".join(
                f"{x['ratio_from']:g}-{x['ratio_to']:g}: "
                + (f"{100 * x['top1']:.0f} % of {x['cases']}" if x["cases"] else "no case")
                for x in b["top1_by_effect_to_model_form"]))
        print(f"wrote {out}/{tier}/benchmark.json")
    return 0


def cmd_import(args) -> int:
    from hwm_sim.apps.diagnosis.importer import import_logs

    out = Path(args.out)
    with StagedOutput(out, force=args.force, inputs=[args.source, args.mapping]) as path:
        names = [p.name for p in import_logs(args.source, args.mapping, path, log=_log,
                                             compress=args.compress == "zstd")]
    for name in names:
        print(f"wrote {out / name}")
    return 0


def cmd_reindex(args) -> int:
    from hwm_msgs_py.reindex import reindex

    result = reindex(args.bag)
    for note in result.notes:
        print(note)
    print(f"wrote {result.metadata} ({result.message_count} messages in {len(result.files)} file(s))")
    return 0


def _compress_argument(parser: argparse.ArgumentParser) -> None:
    # zstd by default: a 15 s run's bag is 5x smaller and, with less to write, no slower (bench/bench_simulate.py)
    parser.add_argument("--compress", choices=["zstd", "none"], default="zstd",
                        help="MCAP chunk compression (default zstd; Jazzy, Foxglove and PlotJuggler read both)")


def cmd_export(args) -> int:
    from hwm_msgs_py.frames import export_bag

    topics = [t.strip() for t in args.topics.split(",") if t.strip()] if args.topics else None
    for path in export_bag(args.bag, args.out, args.format, topics, force=args.force):
        print(f"wrote {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="hwm", description="Washing-machine suspension simulator (LG WD-8990TDS)")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("simulate", help="run one spin offline and write a rosbag2 MCAP bag")
    s.add_argument("--out", required=True, help="bag directory to create")
    s.add_argument("--config", help="machine config YAML (default: config/lg_wd8990tds.yaml)")
    s.add_argument("--model", choices=["6dof", "3dof", "2dof"], help="thesis Model 1, 2 or 3 (default from config)")
    s.add_argument("--layout", help="damper layout, e.g. R1L2 (stock), R2L2, R3L3")
    g = s.add_mutually_exclusive_group()
    g.add_argument("--speed-rpm", type=SPEED_RPM, help="spin-up to this speed, thesis eq. (2.28)")
    g.add_argument("--program", help="speed programme YAML (list of hold_rpm / ramp_to_rpm / spinup_to_rpm steps)")
    s.add_argument("--duration", type=DURATION_S, help="simulated seconds (default from config)")
    s.add_argument("--unbalance-kg", type=number(0.0, unit="kg"))
    s.add_argument("--unbalance-z", type=number(unit="m"), help="axial position of the unbalance, m")
    s.add_argument("--seed", type=SEED, help="sensor noise / gain-error seed")
    s.add_argument("--run-id", help="run_id in /rig/run_info (default: the bag's name)")
    s.add_argument("--force", action="store_true", help="replace --out if it is a bag hwm wrote")
    _compress_argument(s)
    s.set_defaults(func=cmd_simulate)

    k = sub.add_parser("build-kernels", help="compile the kernels ahead of time into the cache (what the first "
                                            "run does when they are missing; again after a failed build)")
    k.set_defaults(func=cmd_build_kernels)

    m = sub.add_parser("summary", help="Table 3.2 statistics (and plots) of any contract bag")
    m.add_argument("bag")
    m.add_argument("--json", action="store_true")
    m.add_argument("--plot", metavar="DIR", help="write timeseries.png, orbit.png, runup.png there")
    m.add_argument("--window", nargs=2, type=number(0.0, unit="s"), metavar=("START", "END"),
                   help="steady-state window, s after the first scan (default: the last 10 s)")
    m.add_argument("--force", action="store_true", help="replace --plot DIR if it is a plot folder hwm wrote")
    m.set_defaults(func=cmd_summary)

    v = sub.add_parser("validate", help="regenerate docs/validation.md (Table 3.2, models, convergence)")
    v.add_argument("--out", default="docs/validation.md")
    v.add_argument("--config")
    v.add_argument("--quick", action="store_true", help="shorter runs, for a smoke test")
    v.set_defaults(func=cmd_validate)

    from hwm_sim.apps.studies import add_study_parser
    add_study_parser(sub)

    d = sub.add_parser("diagnose", help="sim-to-real gap diagnosis of a data set (folder of bags or summary CSV)")
    d.add_argument("dataset",
                   help="folder of contract bags, or of a summary CSV (channel, speed_rpm, max, min, amplitude)")
    d.add_argument("--out", required=True, help="report directory to create (report.json, report.md, PNGs)")
    d.add_argument("--config", help="nominal machine config YAML (default: config/lg_wd8990tds.yaml)")
    d.add_argument("--jobs", type=JOBS, help="parallel fits on local threads (default: all cores)")
    d.add_argument("--effects", help="comma-separated candidate ids (default: every installed effect)")
    d.add_argument("--heldout", help="comma-separated run_ids to keep as test runs (default: every third run by speed)")
    d.add_argument("--scheduler", metavar="ADDRESS", help="run the fits on a Dask distributed cluster")
    d.add_argument("--no-plots", action="store_true")
    d.add_argument("--force", action="store_true", help="replace --out if it is a report hwm wrote")
    d.set_defaults(func=cmd_diagnose)

    b = sub.add_parser("gap-benchmark", help="blind benchmark of the diagnosis on generated data sets")
    b.add_argument("--cases", type=integer(1, 100000), default=60)
    b.add_argument("--seed", type=SEED, default=0)
    b.add_argument("--out", required=True)
    b.add_argument("--jobs", type=JOBS, help="cases diagnosed in parallel processes (default 1)")
    b.add_argument("--tier", help="comma-separated tiers: clean, nuisance, out_of_library (default: all three)")
    b.add_argument("--scheduler", metavar="ADDRESS", help="run the cases on a Dask distributed cluster")
    b.add_argument("--config")
    b.add_argument("--design",
                   help="runs of every data set: 4 of 8 s (default, the documented figures) or 6 of 15 s "
                        "(shaped like issue 8's data sets; about 3x the time)")
    b.add_argument("--keep-data", action="store_true", help="keep every case's bags (about 12 MB each)")
    b.add_argument("--force", action="store_true", help="replace --out if it is a benchmark hwm wrote")
    b.add_argument("--resume", action="store_true",
                   help="continue an interrupted run in --out (its <tier>/results.jsonl) with the same --cases "
                        "and --seed")
    b.add_argument("--score-only", action="store_true",
                   help="score the cases an interrupted run in --out finished (same --cases and --seed), run no more")
    b.set_defaults(func=cmd_gap_benchmark)

    im = sub.add_parser("import", help="lab logs (CSV, NI TDMS) to contract bags, with a mapping file")
    im.add_argument("source", help="a log file, or a folder of them (one run each)")
    im.add_argument("--mapping", required=True, help="YAML: format, time, channels (names and units), run_info")
    im.add_argument("--out", required=True, help="data set folder to create (one bag per log)")
    im.add_argument("--force", action="store_true", help="replace --out if it is a data set hwm imported")
    _compress_argument(im)
    im.set_defaults(func=cmd_import)

    ri = sub.add_parser("reindex", help="rebuild a bag's metadata.yaml from its .mcap files (a killed recorder)")
    ri.add_argument("bag", help="rosbag2 directory")
    ri.set_defaults(func=cmd_reindex)
    ex = sub.add_parser("export", help="every topic of a bag as a CSV or Parquet table (one file per topic)")
    ex.add_argument("bag", help="rosbag2 bag (directory or .mcap file)")
    ex.add_argument("--format", choices=["csv", "parquet"], default="csv", help="default csv (parquet needs pyarrow)")
    ex.add_argument("--out", required=True, help="directory to create; nothing is overwritten")
    ex.add_argument("--topics", help="comma-separated topics (default: all)")
    ex.add_argument("--force", action="store_true", help="replace --out if it is an export hwm wrote")
    ex.set_defaults(func=cmd_export)

    try:
        from hwm_bridge.bringup import add_run_parser
    except ImportError:
        pass
    else:
        add_run_parser(sub)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    previous = signal.signal(signal.SIGTERM, raise_terminated)
    try:
        return args.func(args)
    except HwmError as exc:
        # one line, whatever a library put into the message it wrapped
        print(f"hwm {args.command}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except Terminated:
        print(f"hwm {args.command}: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    except BrokenPipeError:          # output piped into head & co.: not an error of ours
        sys.stderr = open(os.devnull, "w")
        return 0
    except KeyboardInterrupt:
        print(f"hwm {args.command}: interrupted", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
