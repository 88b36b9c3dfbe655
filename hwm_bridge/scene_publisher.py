"""What sim_node publishes for 3D viewers: ``/robot_description`` (the machine's URDF, latched),
``/tf_static`` and ``/tf`` (see :mod:`hwm_msgs_py.scene`) and ``/hwm/markers``.

``tf2_msgs`` is not in the PyPI Jazzy wheels: without it (``python -m hwm_bridge.msgs_build``
builds it) /tf and /tf_static are not published live, said once in the log; the markers and the
URDF still go out, and /tf still reaches the recorder in sim_node's bundle (its CDR comes from
the rosbags typestore, which knows the type).  Every publisher here is keep-last, so a slow
viewer loses frames and never holds the simulation back.
"""
from __future__ import annotations

from collections.abc import Sequence

from rclpy.node import Node
from rclpy.qos import QoSProfile
from std_msgs.msg import String

from hwm_msgs_py.scene import Scene, tf_series
from hwm_msgs_py.topics import MARKER_ARRAY, MARKERS, ROBOT_DESCRIPTION, TF, TF_MESSAGE, TF_STATIC
from hwm_msgs_py.typestore import serialize
from hwm_sim.core.samples import TruthSamples

from .common import ros_type, stream_qos

# a 3D view needs no more (simulated time)
MARKER_RATE_HZ = 30.0
# Reliable keep-last: a lagging reader loses the oldest, never stalls the simulation.  A second
# (1 kHz) of history lets a reader that falls behind for less than that still get every sample
# repaired; tf2_ros's listener itself asks for keep-last 100.
_TF_DEPTH = 1000


class ScenePublisher:
    """The scene of ``scene`` on ``node``: the latched topics go out here, /tf and the markers as
    parts of sim_node's bundle (:meth:`parts`), so the recorder gets every one of them."""

    def __init__(self, node: Node, scene: Scene):
        self.node, self.scene = node, scene
        latched = stream_qos(1, latched=True)
        self.description = node.create_publisher(String, ROBOT_DESCRIPTION, latched)
        self.description.publish(String(data=scene.urdf()))
        markers = node.create_publisher(ros_type(MARKER_ARRAY), MARKERS, QoSProfile(depth=10))
        try:
            tf_type = ros_type(TF_MESSAGE)
        except LookupError as exc:
            node.get_logger().warning(f"{exc}: {TF} and {TF_STATIC} are not published live (build it with "
                                      "`python -m hwm_bridge.msgs_build DIR` and put DIR/python on PYTHONPATH); "
                                      f"{MARKERS} and {ROBOT_DESCRIPTION} are, and the recorder still records {TF}")
            tf = self.tf_static = None
        else:
            tf = node.create_publisher(tf_type, TF, QoSProfile(depth=_TF_DEPTH))
            self.tf_static = node.create_publisher(tf_type, TF_STATIC, latched)
        # topic -> (publisher or None when it cannot go out live, type), for StreamPublishers
        self.streams = {TF: (tf, TF_MESSAGE), MARKERS: (markers, MARKER_ARRAY)}
        self._static_sent = False
        self._next_marker_t: float | None = None

    def parts(self, truth: TruthSamples, epoch_ns: int = 0) -> list[tuple[str, Sequence]]:
        """/tf for every sample of ``truth`` and markers at :data:`MARKER_RATE_HZ`, as (topic, CDR messages),
        stamped ``epoch_ns`` plus the sample time as the truth topics are; /tf_static goes out the first time."""
        if not len(truth):
            return []
        if self.tf_static is not None and not self._static_sent:
            self.tf_static.publish(serialize(self.scene.tf_static_msg(epoch_ns + int(round(truth.t[0] * 1e9)))))
            self._static_sent = True
        if self._next_marker_t is None:
            self._next_marker_t = float(truth.t[0])
        markers = []
        for i in range(len(truth)):
            if truth.t[i] >= self._next_marker_t:
                stamp = epoch_ns + int(round(truth.t[i] * 1e9))
                markers.append(serialize(self.scene.markers_msg(stamp, truth.pos[i], truth.quat_xyzw[i])))
                self._next_marker_t = float(truth.t[i]) + 1.0 / MARKER_RATE_HZ
        return [(TF, tf_series(truth, epoch_ns=epoch_ns).payload), (MARKERS, markers)]
