"""What ``hwm study`` chooses from, kept apart from the studies so that the command line's parser
is built without importing them (and the numba kernels and scipy they pull in)."""
from __future__ import annotations

STUDY_NAMES = ("control", "dampers", "layouts", "springs")
CABINETS = ("rigid", "compliant")
DEFAULT_CONTROLLERS = ("passive", "skyhook_onoff", "skyhook_continuous", "groundhook", "speed_scheduled",
                       "lqr_clipped", "adaptive_scheduled")
