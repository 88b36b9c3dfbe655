"""The benchmarks' baseline writer: rosbags' own ``Writer``, one ``write()`` per message in time
order (what a user of rosbags would write), for bench_bag_write.py and bench_simulate.py.

It writes the messages :func:`hwm_msgs_py.bag.write_samples_bag` writes for the same run (the
latched ``/rig/run_info``, ``/tf_static`` and, with a scene, ``/robot_description``; then every
truth topic, ``/tf`` and every rig topic), made by the same converters, so the two bags hold the
same messages and a comparison of their times is like for like (the benchmarks check the
message counts agree).
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

from hwm_msgs_py.contract import run_epoch_ns
from hwm_msgs_py.convert import rig_series, run_info_msg, truth_series
from hwm_msgs_py.scene import Scene, tf_series, tf_static_msg, truth_mounts
from hwm_msgs_py.topics import ROBOT_DESCRIPTION, RUN_INFO, STRING, TF_MESSAGE, TF_STATIC, topic_spec
from hwm_msgs_py.typestore import msg_class, serialize, typestore
from hwm_sim.core.samples import RigSamples, TruthSamples


def rosbags_write(path: str | Path, truth: TruthSamples, rig: RigSamples, info: Mapping, compress: bool,
                  scene: Scene | None = None) -> None:
    """The bag ``write_samples_bag(path, truth, rig, info, scene=scene, compress=compress)`` writes, by rosbags."""
    epoch = run_epoch_ns(info)
    series = [*truth_series(truth, epoch_ns=epoch), tf_series(truth, epoch_ns=epoch), *rig_series(rig)]
    start = int(min(s.log_ns[0] for s in series))
    latched = [(RUN_INFO, STRING, run_info_msg(info)),
               (TF_STATIC, TF_MESSAGE, scene.tf_static_msg(start) if scene is not None
                else tf_static_msg(start, truth_mounts(truth)))]
    if scene is not None:
        latched.append((ROBOT_DESCRIPTION, STRING, msg_class(STRING)(data=scene.urdf())))
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    if compress:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.open()

    def connection(topic: str, msgtype: str):
        spec = topic_spec(topic)
        assert spec is not None, topic
        return writer.add_connection(topic, msgtype, typestore=typestore(), offered_qos_profiles=[spec.qos])

    try:
        for topic, msgtype, msg in latched:
            writer.write(connection(topic, msgtype), start, serialize(msg, msgtype))
        conns = [connection(s.topic, s.msgtype) for s in series]
        log_ns = np.concatenate([s.log_ns for s in series])
        which = np.repeat(np.arange(len(series)), [len(s) for s in series])
        row = np.concatenate([np.arange(len(s)) for s in series])
        order = np.argsort(log_ns, kind="stable")
        for t, k, r in zip(log_ns[order].tolist(), which[order].tolist(), row[order].tolist()):
            writer.write(conns[k], t, series[k].payload[r].tobytes())
    finally:
        writer.close()
