"""Damper controllers: map what a rig measures to damper friction-level commands.

No ROS here: ``control_node`` feeds a :class:`Controller` the ``/rig`` readings and publishes
what it returns, and a study can drive the same object offline.  Controllers are found
through the ``hwm_sim.controllers`` entry-point group, so a lab's package adds its own.
"""
from hwm_sim.core.control.base import (
    Controller,
    ControllerError,
    Param,
    available_controllers,
    load_compiled_laws,
    load_controller,
)

__all__ = ["Controller", "ControllerError", "Param", "available_controllers", "load_compiled_laws", "load_controller"]
