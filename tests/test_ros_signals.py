"""SIGINT and SIGTERM stop a node process between callbacks, never in the middle of one: rclpy's
own handlers raised KeyboardInterrupt wherever the node was, and when that was inside the
recorder's tick, between writing its held messages and forgetting them, closing the bag wrote
them again (repeated /rig/loadcell and /rig/lvdt stamps at the end of the SIGTERM test's bag,
``hwm run --processes``).  And a recorder tick cut short anyway (by an error) never writes a
message twice."""
from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from ros_helpers import REPO, ros_env, use_domain

DOMAIN = 86

# a node whose timer callback takes a second, and so does its on_exit (closing a bag); "slow" also
# takes a second to make the node
_CHILD = """
import sys, time
from rclpy.node import Node
from hwm_bridge.common import node_main

def say(word):
    print(word, flush=True)

def busy(what):
    say(what)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 1.0:
        pass
    say(what + " done")

def make(argv):
    if sys.argv[1] == "slow":
        say("making")
        time.sleep(1.0)
    node = Node("signal_probe")
    node.on_exit = lambda: busy("on_exit")
    node.create_timer(0.05, lambda: busy("callback"))
    say("made")
    return node

sys.exit(node_main(make, ["probe"]))
"""


def _signalled(tmp_path: Path, mode: str, *signals: tuple[str, int]) -> tuple[int, list[str], str]:
    """Run the probe node, send each signal of ``signals`` once its output has the line named with it;
    its status, output lines and stderr."""
    out = tmp_path / f"{mode}.out"
    with out.open("w") as fh:
        proc = subprocess.Popen([sys.executable, "-c", _CHILD, mode], cwd=REPO, env=ros_env(DOMAIN, tmp_path / "log"),
                                stdout=fh, stderr=subprocess.PIPE, text=True)
        try:
            for when, sig in signals:
                t0 = time.monotonic()
                while when not in out.read_text().splitlines():
                    assert proc.poll() is None and time.monotonic() - t0 < 60, out.read_text()
                    time.sleep(0.02)
                proc.send_signal(sig)
            _, err = proc.communicate(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    return proc.returncode, out.read_text().splitlines(), err


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_in_a_callback_stops_the_node_once_the_callback_has_returned(tmp_path, sig):
    rc, lines, err = _signalled(tmp_path, "busy", ("callback", sig))
    assert rc == 0, err
    assert lines == ["made", "callback", "callback done", "on_exit", "on_exit done"], err
    assert "Traceback" not in err, err


def test_a_second_sigint_lets_on_exit_finish(tmp_path):
    # Ctrl-C in a terminal reaches every node, and `hwm run --processes` passes it on: the recorder
    # gets two, and must still close its bag
    rc, lines, err = _signalled(tmp_path, "busy", ("callback", signal.SIGINT), ("on_exit", signal.SIGINT))
    assert rc == 0, err
    assert lines == ["made", "callback", "callback done", "on_exit", "on_exit done"], err
    assert "Traceback" not in err, err


def test_a_signal_while_the_node_is_being_made_stops_it_once_made(tmp_path):
    # control_node loads its compiled laws first: under load `hwm run --processes` stopped it there
    # (a traceback: "failed to create guard_condition: the given context is not valid")
    rc, lines, err = _signalled(tmp_path, "slow", ("making", signal.SIGINT))
    assert rc == 0, err
    assert lines == ["making", "made", "on_exit", "on_exit done"], err
    assert "Traceback" not in err, err


def test_a_recorder_tick_cut_short_is_finished_by_close_without_repeats(tmp_path, monkeypatch):
    import rclpy
    from rclpy.parameter import Parameter

    from hwm_bridge.recorder import Recorder

    use_domain(monkeypatch, DOMAIN, tmp_path / "log")
    written: list[tuple[str, int]] = []

    class Bag:
        start_ns = 1

        def write(self, topic, log_ns, raw):
            written.append((topic, log_ns))
            if len(written) == 3:
                raise KeyboardInterrupt      # as a signal raises it, just after a write

        def close(self):
            pass

    rclpy.init()
    try:
        rec = Recorder(parameter_overrides=[Parameter("bag_path", value=str(tmp_path / "bag"))])
        rec.bag = Bag()
        messages = [("/rig/lvdt", ns) for ns in range(1, 7)]
        rec.held.extend((topic, ns, b"") for topic, ns in messages)
        with pytest.raises(KeyboardInterrupt):
            rec._tick()
        rec.close()
        rec.destroy_node()
    finally:
        rclpy.try_shutdown()
    assert written == messages
