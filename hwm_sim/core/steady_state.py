"""Steady-state statistics in the layout of the thesis's Table 3.2.

For every channel (LVDT x, y and every loadcell) over a stated time window: the maximum,
the minimum and the amplitude.  The amplitude is the mean over whole drum revolutions of
half the peak-to-peak value in that revolution: it is what the thesis's amplitudes match
(they are slightly below (max - min) / 2, which a single outlying cycle would inflate).
Works on any :class:`~hwm_sim.core.samples.RigSamples`, simulated or measured.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hwm_sim.core.errors import CoreError
from hwm_sim.core.samples import RigSamples

# Table 3.2 row labels of the stock R1L2 channels
THESIS_LABELS = {"x": "x", "y": "y", "spring_right": "F_RSx", "spring_left": "F_LSx",
                 "damper_right_1": "F_RDx", "damper_left_1": "F_LD1x", "damper_left_2": "F_LD2x"}


class WindowError(CoreError):
    """Raised when the requested statistics window does not fit the run."""


@dataclass(frozen=True)
class ChannelStats:
    """Maximum, minimum and amplitude of one channel over a window (Table 3.2's columns)."""
    channel: str
    max: float
    min: float
    amplitude: float
    unit: str


@dataclass(frozen=True)
class Window:
    """A time window in seconds after the first DAQ scan."""
    start_s: float
    end_s: float

    def describe(self) -> str:
        """The window in words, for tables and reports."""
        return f"{self.start_s:.3f}-{self.end_s:.3f} s after the first scan"


def default_window(duration_s: float, length_s: float = 10.0) -> Window:
    """The last ``length_s`` seconds of the run (the last half if the run is shorter)."""
    length = min(length_s, duration_s / 2)
    return Window(duration_s - length, duration_s)


TABLE_SPEEDS = (610.99, 764.77)      # Table 3.2 measured speeds ("600" and "800" rpm)
RUN_S, WINDOW = 70.0, Window(60.0, 70.0)   # the rot-z spin-up transient has died out by ~55 s


def channels(rig: RigSamples) -> dict[str, tuple[np.ndarray, str]]:
    """The Table 3.2 channels of ``rig`` (LVDT x, y and every loadcell) with their units."""
    out = {"x": (rig.lvdt[:, 0], "m"), "y": (rig.lvdt[:, 1], "m")}
    out.update({name: (values, "N") for name, values in rig.loadcell.items()})
    return out


def revolution_amplitude(values: np.ndarray, drum_angle: np.ndarray) -> float:
    """Mean half peak-to-peak over whole drum revolutions (plain half range if < 1 rev)."""
    return revolution_amplitudes(values[:, None], drum_angle)[0]


def revolution_amplitudes(values: np.ndarray, drum_angle: np.ndarray) -> list[float]:
    """:func:`revolution_amplitude` of every column of ``values`` (N, C): the revolutions are
    found once for all channels."""
    rev = np.floor((drum_angle - drum_angle[0]) / (2 * math.pi)).astype(np.int64)
    whole = rev < rev[-1]                      # drop the partial last revolution
    if rev[-1] < 1 or not whole.any():
        return [0.5 * float(hi - lo) for hi, lo in zip(values.max(axis=0), values.min(axis=0))]
    v, r = values[whole], rev[whole]
    starts = np.flatnonzero(np.diff(r, prepend=-1))
    half = 0.5 * (np.maximum.reduceat(v, starts, axis=0) - np.minimum.reduceat(v, starts, axis=0))
    # each channel's mean over its own contiguous row, as a 1-D mean sums (pairwise)
    return [float(np.mean(h)) for h in np.ascontiguousarray(half.T)]


def steady_state(rig: RigSamples, window: Window | None = None) -> tuple[Window, list[ChannelStats]]:
    """Table 3.2 statistics of every channel over ``window`` (default: the last 10 s, or half of a shorter run)."""
    t = rig.t
    window = window or default_window(float(t[-1]))
    # one scan of slack: a window that ends at the run's last stamp must fit
    slack = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    if not 0.0 <= window.start_s < window.end_s <= float(t[-1]) + slack:
        raise WindowError(f"window {window.start_s:g}-{window.end_s:g} s does not fit the run "
                          f"(0-{t[-1]:.3f} s after the first scan; start must be < end)")
    sel = (t >= window.start_s) & (t <= window.end_s)
    if sel.sum() < 2:
        raise WindowError(f"window {window.describe()} holds fewer than 2 scans (run lasts {t[-1]:.3f} s)")
    stats = []
    for name, (values, unit) in channels(rig).items():
        v = values[sel]
        stats.append(ChannelStats(name, float(v.max()), float(v.min()),
                                  revolution_amplitude(v, rig.drum_angle[sel]), unit))
    return window, stats


def format_table(stats: list[ChannelStats], window: Window, title: str = "") -> str:
    """Plain-text Table 3.2 layout: displacements in mm, forces in N."""
    lines = [title] if title else []
    lines.append(f"steady-state window: {window.describe()}")
    lines.append(f"{'quantity':<24}{'max':>10}{'min':>10}{'amplitude':>11}  unit")
    for s in stats:
        scale, unit = (1e3, "mm") if s.unit == "m" else (1.0, s.unit)
        label = THESIS_LABELS.get(s.channel, s.channel)
        lines.append(f"{label + ' (' + s.channel + ')' if label != s.channel else label:<24}"
                     f"{s.max * scale:>10.3f}{s.min * scale:>10.3f}{s.amplitude * scale:>11.3f}  {unit}")
    return "\n".join(lines)
