"""SIGTERM during `hwm run` (a supervisor stopping it, `timeout`, `docker stop`) does what Ctrl-C
does: the recorder closes the bag, which is renamed to --out, complete and indexed, marked as an
interrupted run, and the exit status says so (143 = 128 + SIGTERM, as a shell reports it)."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader
from reliability_helpers import run_hwm
from ros_helpers import ros_env

from hwm_msgs_py.rig_reader import read_rig_bag


def _rig_readings(path: Path) -> int:
    """/rig/lvdt messages in the complete chunks of an MCAP file being written."""
    lvdt, n = set(), 0
    with path.open("rb") as fh:
        try:
            for r in StreamReader(fh).records:
                if isinstance(r, Channel) and r.topic == "/rig/lvdt":
                    lvdt.add(r.id)
                n += isinstance(r, Message) and r.channel_id in lvdt
        except Exception:       # the torn tail after the last complete chunk
            pass
    return n


def _recording(root: Path, name: str, timeout: float = 120.0) -> None:
    """Wait until the recorder, writing into its staging folder, has flushed 1.5 s of the rig's
    readings (1 kHz).  A chunk on disk is not enough: under load control_node took 6 s to start, and
    sensor_bridge holds the readings back until it subscribes, so the first chunks can be truth only."""
    t0 = time.monotonic()
    while not any(_rig_readings(f) >= 1500 for f in root.glob(f".{name}.*.partial/{name}/**/*.mcap")):
        assert time.monotonic() - t0 < timeout, "the recorder never wrote 1.5 s of the rig's readings"
        time.sleep(0.2)


@pytest.mark.parametrize("processes", [False, True], ids=["one-process", "processes"])
def test_sigterm_during_hwm_run_closes_the_bag_like_ctrl_c(tmp_path, processes):
    env = ros_env(70 + processes, tmp_path / "log")
    out = tmp_path / "bag"
    proc = subprocess.Popen([sys.executable, "-m", "hwm_sim.cli", "run", "--duration", "60", "--out", str(out),
                             *(["--processes"] if processes else [])], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _recording(tmp_path, out.name)
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 128 + signal.SIGTERM, stdout[-2000:] + stderr[-2000:]
    assert "hwm run: terminated; the bag holds what was recorded (exit status 143)" in stderr, stderr[-2000:]
    assert "Traceback" not in stderr, stderr[-3000:]
    # the bag is at --out, nothing is left beside it, and the report names --out, not the staging folder
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag", "log"]
    assert f"recorder: bag {out} (" in stdout and ".partial" not in stdout + stderr, stdout[-2000:]
    assert json.loads((out / ".hwm-output.json").read_text())["complete"] is False
    # complete: metadata.yaml lists every file, each closed with its summary, and the readers take it
    info = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    files = sorted(p.relative_to(out).as_posix() for p in out.rglob("*.mcap"))
    assert sorted(info["relative_file_paths"]) == files
    for name in files:
        with (out / name).open("rb") as fh:
            assert make_reader(fh).get_summary() is not None, name
    rig = read_rig_bag(out)
    assert 1.0 < rig.t[-1] < 59.0
    rc, _, err = run_hwm("summary", str(out))
    assert rc == 0, err
