"""The one exception family of hwm_sim: every error a user can fix derives from
:class:`HwmError`, so the CLI and the nodes catch one class and print one line, while any
other exception is a programming bug and keeps its traceback.  :class:`Terminated` (SIGTERM)
is no error: it unwinds like Ctrl-C.

Each layer has its own base: :class:`CoreError` here, ``hwm_msgs_py.errors.HwmDataError`` for
rig data and bags, ``hwm_sim.apps.errors.AppError`` for the applications and
``hwm_bridge.errors.NodeError`` for the ROS nodes.  The layer bases are also ``ValueError``:
every one of them is raised for a value (a file, a key, an argument) that is unusable.
"""
from __future__ import annotations


class HwmError(Exception):
    """Raised for bad input a user can fix; the message names the file, key or argument."""


class CoreError(HwmError, ValueError):
    """Raised by the core layer (config, spin programmes, model, analyses, controllers)."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is (the CLI installs :func:`raise_terminated` for it), so
    that it unwinds like Ctrl-C: outputs are closed or cleaned up, never left half written."""


def raise_terminated(signum, frame):
    """The CLI's SIGTERM handler."""
    raise Terminated()
