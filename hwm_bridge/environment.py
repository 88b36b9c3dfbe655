"""Environment defaults of the node suite (each applies only where the user has not set it)."""
from __future__ import annotations

import os

# Fast DDS publication mode.  Synchronous (rmw_fastrtps's default) sends inside publish(), so the
# node's one Python thread pays every send and every wake-up of every reader; asynchronous hands
# the message to Fast DDS's own sending thread.  Measured with bench/bench_ros.py (docs/bench_ros.md):
# beside a slow reliable keep-all reader the simulation kept real time only this way.
PUBLICATION_MODE = {"RMW_FASTRTPS_PUBLICATION_MODE": "ASYNCHRONOUS"}
# what the PyPI wheels need on one machine (`hwm run`)
RUN_DEFAULTS = {"RMW_IMPLEMENTATION": "rmw_fastrtps_cpp", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                **PUBLICATION_MODE}


def apply_defaults(defaults: dict[str, str]) -> None:
    """Set each variable of ``defaults`` that is not set yet (read by rclpy.init)."""
    for key, value in defaults.items():
        os.environ.setdefault(key, value)
