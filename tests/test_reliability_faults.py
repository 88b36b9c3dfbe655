"""Faults, not bad values: SIGTERM and a full disk during `hwm simulate`, `--force` over hwm's own
output, a writer SIGKILLed at random moments (with and without file rotation) and `hwm
reindex` salvaging up to the last complete chunk, memory and range checks (docs/reliability.md)."""
from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from reliability_helpers import assert_refused, run_hwm, snapshot

from hwm_msgs_py.convert import rig_series
from hwm_msgs_py.errors import BagError
from hwm_msgs_py.reindex import reindex
from hwm_msgs_py.rig_reader import read_rig_bag, read_topics
from hwm_msgs_py.split_bag import SplitBagWriter
from hwm_msgs_py.topics import QOS_STREAM
from hwm_sim.core.config import load_config
from hwm_sim.core.outputs import MARKER
from hwm_sim.core.pipeline import available_memory_bytes, offline_run, profile_from_args, run_memory

REPO = Path(__file__).resolve().parents[1]
CFG = load_config()
CHUNK = 2**20                   # rosbags closes an MCAP chunk once it holds more than this
RECORD = 31                     # MCAP message record header + its index entry, bytes


def _hwm(*argv, cwd, **popen):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.Popen([sys.executable, "-m", "hwm_sim.cli", *argv], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen)


def _wait_for_staging(root: Path, name: str, timeout: float = 60.0) -> None:
    t0 = time.monotonic()
    while not list(root.glob(f".{name}.*.partial/{name}")):
        assert time.monotonic() - t0 < timeout, "the run never started writing"
        time.sleep(0.05)


def test_sigterm_during_simulate_leaves_nothing_and_keeps_the_old_bag(tmp_path):
    rc, _, err = run_hwm("simulate", "--out", str(tmp_path / "b"), "--duration", "0.5")
    assert rc == 0, err
    before = snapshot(tmp_path)
    # killed while the new bag is being written (the 67 MB .mcap without metadata)
    proc = _hwm("simulate", "--out", "b", "--force", "--duration", "30", cwd=tmp_path)
    _wait_for_staging(tmp_path, "b")
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert err.strip().splitlines()[-1] == "hwm simulate: terminated"
    assert snapshot(tmp_path) == before                       # the old bag as it was, nothing beside it
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b"]


def _limit_file_size():
    resource.setrlimit(resource.RLIMIT_FSIZE, (2_000_000, 2_000_000))
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)            # then write() fails with EFBIG


def test_a_full_disk_is_a_named_error_and_leaves_nothing_half_written(tmp_path):
    (tmp_path / "keep.txt").write_text("mine\n")
    before = snapshot(tmp_path)
    proc = _hwm("simulate", "--out", "b", "--duration", "3", cwd=tmp_path, preexec_fn=_limit_file_size)
    _, err = proc.communicate(timeout=120)
    lines = err.strip().splitlines()
    # progress lines may come first (a log shows them): the error is the one last line, no traceback
    assert proc.returncode == 2 and "Traceback" not in err, err
    assert [line for line in lines if "error" in line] == lines[-1:], err
    assert lines[-1].startswith("hwm simulate: error: --out b: File too large while writing"), err
    assert snapshot(tmp_path) == before and sorted(p.name for p in tmp_path.iterdir()) == ["keep.txt"]


def test_force_replaces_only_hwms_own_output_and_only_once_the_new_one_is_complete(tmp_path):
    out = tmp_path / "b"
    assert run_hwm("simulate", "--out", str(out), "--duration", "0.3", "--seed", "1")[0] == 0
    assert (out / MARKER).is_file()
    first = read_rig_bag(out)
    rc, _, err = run_hwm("simulate", "--out", str(out), "--duration", "0.3")
    assert_refused(rc, err, "simulate", f"--out {out} exists")
    assert run_hwm("simulate", "--out", str(out), "--duration", "0.4", "--seed", "2", "--force")[0] == 0
    second = read_rig_bag(out)
    assert len(first) == 300 and len(second) == 400
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b"]
    # a bag hwm did not write (no marker) is never replaced, --force or not
    (out / MARKER).unlink()
    rc, _, err = run_hwm("simulate", "--out", str(out), "--duration", "0.3", "--force")
    assert_refused(rc, err, "simulate", "was not written by hwm")
    assert len(read_rig_bag(out)) == 400


def test_import_refuses_a_run_id_that_would_escape_out(tmp_path):
    import yaml
    from test_reliability_inputs import _log, _mapping

    for run_id in ("../escaped_run", str(tmp_path / "abs_run")):
        m = _mapping()
        m["run_info"]["run_id"] = run_id
        (tmp_path / "map.yaml").write_text(yaml.safe_dump(m))
        _log(tmp_path / "log.csv", np.arange(300, dtype=float))
        rc, _, err = run_hwm("import", str(tmp_path / "log.csv"), "--mapping", str(tmp_path / "map.yaml"),
                             "--out", str(tmp_path / "ds" / "set"))
        assert_refused(rc, err, "import", "run_info.run_id", "cannot be used as a file name")
        assert sorted(p.name for p in tmp_path.iterdir()) == ["log.csv", "map.yaml"]


def test_huge_or_tiny_durations_are_refused_before_allocating():
    t0 = time.perf_counter()
    rc, _, err = run_hwm("simulate", "--out", "never", "--duration", "1e9")
    assert_refused(rc, err, "simulate", "--duration 1e+09 s needs", "GiB")
    assert time.perf_counter() - t0 < 10
    rc, _, err = run_hwm("simulate", "--out", "never", "--duration", "1e-9")
    assert_refused(rc, err, "simulate", "shorter than two samples")
    assert not Path("never").exists()


def test_a_run_that_does_not_fit_in_memory_is_refused_at_once(tmp_path):
    """A duration whose whole estimate (samples and the bag writer's window, not the sample arrays
    alone) is 30 % above the memory available now: refused before any file, in seconds."""
    from hwm_msgs_py.bag import WRITE_WINDOW_BYTES
    have = available_memory_bytes()
    if have is None:
        pytest.skip("no /proc/meminfo")
    per_s = run_memory(CFG, 1000.0, 0).peak / 1000.0
    duration = 1.3 * (have - WRITE_WINDOW_BYTES) / per_s
    t0 = time.perf_counter()
    rc, _, err = run_hwm("simulate", "--out", str(tmp_path / "never"), "--duration", f"{duration:.0f}")
    assert_refused(rc, err, "simulate", "--duration", "GiB available")
    assert time.perf_counter() - t0 < 10
    assert not list(tmp_path.iterdir())


# hwm simulate, its peak RSS measured from where offline_run checks the memory (clear_refs resets
# VmHWM), beside the estimate it checked against
_MEASURE = """
import json, sys
import hwm_sim.core.pipeline as pipeline
from hwm_sim.cli import main
def status(key):
    with open("/proc/self/status") as fh:
        return next(int(line.split()[1]) * 1024 for line in fh if line.startswith(key + ":"))
seen = {}
check = pipeline.check_run_size
def measured(cfg, duration_s, flag="--duration", sink_bytes=0):
    check(cfg, duration_s, flag, sink_bytes)
    with open("/proc/self/clear_refs", "w") as fh:
        fh.write("5")
    seen.update(rss=status("VmRSS"), estimate=pipeline.run_memory(cfg, duration_s, sink_bytes).peak)
pipeline.check_run_size = measured
assert main(sys.argv[1:]) == 0
print(json.dumps({"increase": status("VmHWM") - seen["rss"], "estimate": seen["estimate"]}))
"""


@pytest.mark.skipif(not os.access("/proc/self/clear_refs", os.W_OK), reason="needs Linux's clear_refs")
@pytest.mark.parametrize("duration", [5, 15, 60])
def test_the_memory_estimate_is_within_a_factor_1_5_of_the_peak_rss(tmp_path, duration):
    import json
    proc = subprocess.run([sys.executable, "-c", _MEASURE, "simulate", "--out", str(tmp_path / "b"), "--duration",
                           str(duration)], env=dict(os.environ, PYTHONPATH=str(REPO)), capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    seen = json.loads(proc.stdout.strip().splitlines()[-1])
    assert 1 / 1.5 <= seen["estimate"] / seen["increase"] <= 1.5, seen


@pytest.fixture(scope="module")
def short_bag(tmp_path_factory):
    bag = tmp_path_factory.mktemp("short") / "b3"
    assert run_hwm("simulate", "--out", str(bag), "--duration", "3")[0] == 0
    return bag


def test_summary_window_beyond_the_bag_is_refused(short_bag):
    rc, _, err = run_hwm("summary", str(short_bag), "--window", "0", "100")
    assert_refused(rc, err, "summary", "--window", "does not fit the run", "0-2.999 s")
    rc, out, _ = run_hwm("summary", str(short_bag), "--window", "1", "3")
    assert rc == 0 and "1.000-3.000 s" in out


def test_heldout_runs_that_are_not_in_the_data_set_are_refused(tmp_path):
    rc, _, err = run_hwm("diagnose", str(REPO / "bags" / "thesis_table_3_2"), "--out", str(tmp_path / "r"),
                         "--heldout", "nope", "--no-plots", "--effects", "mass_error")
    # the data set's notes come first; the error is the last line
    assert_refused(rc, err.strip().splitlines()[-1], "diagnose", "--heldout", "nope", "610.99 rpm")
    assert not (tmp_path / "r").exists()


def test_readers_say_to_reindex_a_bag_without_metadata(tmp_path, short_bag):
    bag = tmp_path / "b"
    bag.mkdir()
    (bag / "b_0.mcap").write_bytes((short_bag / "b3.mcap").read_bytes())
    rc, _, err = run_hwm("summary", str(bag))
    assert_refused(rc, err, "summary", "no metadata.yaml", f"run `hwm reindex {bag}`")
    assert run_hwm("reindex", str(bag))[0] == 0
    assert len(read_rig_bag(bag)) == 3000


# ---------------------------------------------------------------------------------------------
# a writer SIGKILLed at random moments: at most the last (unflushed) chunk is lost

@pytest.fixture(scope="module")
def messages():
    """Every /rig message of a 3 s run in the order a recorder gets them: (topic, log_ns, cdr)."""
    result = offline_run(CFG, profile_from_args(CFG, 800.0), 3.0, run_id="killed")
    series = rig_series(result.rig)
    rows = [(s.topic, s.msgtype, int(ns), bytes(p)) for s in series for ns, p in zip(s.log_ns.tolist(), s.payload)]
    rows.sort(key=lambda r: r[2])
    return result.run_info, rows


def _write_and_die(bag: Path, run_info, rows, n: int, rotate_s: float) -> None:
    """In a forked child: record the first ``n`` rows, then SIGKILL itself (no close, no flush)."""
    pid = os.fork()
    if pid == 0:
        try:
            w = SplitBagWriter(bag, start_ns=rows[0][2], run_info=run_info,
                               max_file_duration_ns=int(rotate_s * 1e9)).open()
            for topic, msgtype in {r[0]: r[1] for r in rows}.items():
                w.add_topic(topic, msgtype, [QOS_STREAM])
            for topic, _, ns, data in rows[:n]:
                w.write(topic, ns, data)
        finally:
            os.kill(os.getpid(), signal.SIGKILL)
    _, status = os.waitpid(pid, 0)
    assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL


@pytest.mark.parametrize("rotate_s", [0.0, 0.7])
def test_a_writer_killed_at_random_moments_loses_at_most_its_last_chunk(tmp_path, messages, rotate_s):
    run_info, rows = messages
    rng = np.random.default_rng(int(rotate_s * 10) + 7)
    for k, n in enumerate(rng.integers(len(rows) // 5, len(rows), size=3).tolist()):
        bag = tmp_path / f"bag{k}"
        _write_and_die(bag, run_info, rows, n, rotate_s)
        original = {p: p.read_bytes() for p in bag.rglob("*.mcap")}
        rc, _, err = run_hwm("summary", str(bag))        # before: the reader says what to run
        assert_refused(rc, err, "summary", f"run `hwm reindex {bag}`")
        rc, _, err = run_hwm("reindex", str(bag))
        assert rc == 0, err
        assert all(p.read_bytes() == data for p, data in original.items())       # never changed
        got = read_topics(bag)
        recovered = sum(len(d) for t, d in got.items() if t.startswith("/rig/") and t != "/rig/run_info")
        # what came back is exactly the first messages written, topic by topic...
        for topic in {r[0] for r in rows}:
            sent = [ns for t, _, ns, _ in rows[:n] if t == topic]
            back = got[topic].log_ns.tolist() if topic in got else []
            assert back == sent[:len(back)], topic
        # ...and what was lost fits in the one chunk that was still in memory
        lost = sum(len(d) + RECORD for _, _, _, d in rows[recovered:n])
        assert lost <= CHUNK + max(len(d) for *_, d in rows) + RECORD, (n, recovered, lost)
        rc, _, err = run_hwm("summary", str(bag), "--json")
        assert rc == 0, err
        # the streams are prefixes from the same first scan: the reader keeps their common span
        assert len(read_rig_bag(bag)) == min(len(d) for t, d in got.items() if t.startswith("/rig/")
                                             and t != "/rig/run_info")


def test_a_writer_killed_before_its_first_chunk_is_named(tmp_path, messages):
    run_info, rows = messages
    _write_and_die(tmp_path / "bag", run_info, rows, 100, 0.0)
    with pytest.raises(BagError, match="no complete chunk to salvage"):
        reindex(tmp_path / "bag")
    rc, _, err = run_hwm("summary", str(tmp_path / "bag"))
    assert_refused(rc, err, "summary", "run `hwm reindex")


def test_an_interrupted_run_is_read_over_its_streams_common_span(tmp_path):
    """A live recording stopped early (`hwm run` interrupted: its marker says incomplete) ends each
    stream where the recorder last got it; the readers take the common span, and refuse the same
    ragged end in a bag that claims to be complete."""
    import json

    from msgs_fixtures import make_rig

    from hwm_msgs_py.bag import BagWriter
    from hwm_msgs_py.contract import ContractError
    rig = make_rig(1000)
    bag = tmp_path / "run"
    with BagWriter(bag, rig.run_info, start_ns=int(rig.stamp_ns[0])) as w:
        for k, s in enumerate(rig_series(rig)):
            keep = len(s) - (300 if k == 0 else 0)       # the first stream ends 0.3 s early
            cid = w.connection(s.topic, s.msgtype)
            for ns, row in zip(s.log_ns[:keep].tolist(), s.payload[:keep]):
                w.write_raw(cid, ns, row)
    (bag / MARKER).write_text(json.dumps({"written_by": "hwm_sim", "complete": True}))
    with pytest.raises(ContractError, match="beyond the common span"):
        read_rig_bag(bag)
    (bag / MARKER).write_text(json.dumps({"written_by": "hwm_sim", "complete": False}))
    assert len(read_rig_bag(bag)) == 700
