"""Pacing a batched simulation to the wall clock: how many batches are due at a tick, when to
give up catching up, and how late the samples went out.

The simulation advances in fixed batches (so a run does not depend on its pacing); a pacer
only decides how many batches a wall-clock tick may run.  Times are integers in ns of a
monotonic clock, so the class needs no ROS and is tested without one.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from .errors import CoreError

# More than this much wall time behind, the backlog is skipped (re-synced) rather than
# burst out: a burst would flood every consumer with stale samples at once.
MAX_CATCH_UP_S = 0.25
# samples kept for the lateness percentiles (a minute at 1 kHz)
LATENESS_WINDOW = 60_000


class PacingError(CoreError):
    """Raised when batch, tick or real-time factor cannot be paced (a parameter error)."""


@dataclass(frozen=True)
class TickPlan:
    """What one tick may do.

    ``batches``: how many batches to run now (paced mode).  ``deadline_ns``: in as-fast-as-
    possible mode, run batches until this wall time, then hand the executor back (``batches``
    is then None).  ``behind_s``: wall seconds behind real time when the backlog is skipped
    (0 when on time).
    """

    batches: int | None
    deadline_ns: int | None = None
    behind_s: float = 0.0


class Pacer:
    """Batches due per wall-clock tick at ``real_time_factor`` simulated seconds per wall second.

    A batch goes out when its last sample is due within half a tick: samples are then at most
    half a tick early or late instead of up to a whole tick late.  ``real_time_factor`` 0 runs
    as fast as possible, keeping 20 % of every tick for the executor (services, commands).
    """

    def __init__(self, batch_period_s: float, tick_s: float, real_time_factor: float):
        if not (batch_period_s > 0 and tick_s > 0):
            raise PacingError(f"batch period ({batch_period_s} s) and tick ({tick_s} s) must be > 0")
        self.batch_period_s = float(batch_period_s)
        self.tick_ns = int(round(tick_s * 1e9))
        self.real_time_factor = real_time_factor
        self.resyncs = 0

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second; 0 = as fast as possible."""
        return self._rtf

    @real_time_factor.setter
    def real_time_factor(self, value: float) -> None:
        if not (math.isfinite(value) and value >= 0):
            raise PacingError(f"real_time_factor must be finite and >= 0, got {value}")
        self._rtf = float(value)
        self.resume()

    def resume(self) -> None:
        """Forget the wall reference: the next tick starts pacing afresh, with no catch-up
        of the time spent paused, waiting or at another rate."""
        self.ref: tuple[int, float] | None = None

    def plan(self, now_ns: int, sim_t: float) -> TickPlan:
        """The batches due at wall time ``now_ns`` for a simulation at ``sim_t``."""
        if self._rtf == 0.0:
            return TickPlan(batches=None, deadline_ns=now_ns + int(0.8 * self.tick_ns))
        if self.ref is None:
            self.ref = (now_ns, sim_t)
        target = self.ref[1] + (now_ns - self.ref[0]) * 1e-9 * self._rtf
        n = int(math.floor((target - sim_t + 0.5e-9 * self.tick_ns) / self.batch_period_s + 1e-9))
        limit = max(1, int(round(MAX_CATCH_UP_S * self._rtf / self.batch_period_s)))
        if n > limit:
            self.resyncs += 1
            return TickPlan(batches=limit, behind_s=(target - sim_t) / self._rtf)
        return TickPlan(batches=max(0, n))

    def done(self, plan: TickPlan, now_ns: int, sim_t: float) -> None:
        """After the tick's batches ran: a tick that skipped a backlog re-syncs to now."""
        if plan.behind_s:
            self.ref = (now_ns, sim_t)

    def due_ns(self, sample_t: np.ndarray) -> np.ndarray | None:
        """Wall time (ns) each sample is due at, or None when unpaced."""
        if self.ref is None or self._rtf == 0.0:
            return None
        return self.ref[0] + (np.asarray(sample_t, float) - self.ref[1]) / self._rtf * 1e9


class Lateness:
    """Wall time a sample went out minus its due time, over the last ``window`` samples."""

    def __init__(self, window: int = LATENESS_WINDOW):
        self._s: deque[float] = deque(maxlen=window)

    def add(self, sent_ns: int, due_ns: np.ndarray) -> None:
        """Samples due at ``due_ns`` went out at ``sent_ns``."""
        self._s.extend(((sent_ns - np.asarray(due_ns, float)) * 1e-9).tolist())

    def percentile_ms(self, q: float) -> float:
        """The ``q``-th percentile in ms (0 before any paced sample)."""
        return float(np.percentile(self._s, q)) * 1e3 if self._s else 0.0

    def max_ms(self) -> float:
        return max(self._s) * 1e3 if self._s else 0.0


class RateMeter:
    """Achieved real-time factor between two readings (simulated over wall seconds)."""

    def __init__(self, now_ns: int, sim_t: float):
        self._first = self._last = (now_ns, sim_t)
        self.value = 0.0

    @staticmethod
    def _factor(reading: tuple[int, float], now_ns: int, sim_t: float) -> float | None:
        wall0, sim0 = reading
        return (sim_t - sim0) / ((now_ns - wall0) * 1e-9) if now_ns > wall0 else None

    def update(self, now_ns: int, sim_t: float) -> float:
        """The factor since the previous update (the previous value if no wall time passed)."""
        factor = self._factor(self._last, now_ns, sim_t)
        if factor is not None:
            self.value = factor
        self._last = (now_ns, sim_t)
        return self.value

    def overall(self, now_ns: int, sim_t: float) -> float:
        """The factor since the first reading (nan if no wall time passed)."""
        factor = self._factor(self._first, now_ns, sim_t)
        return math.nan if factor is None else factor
