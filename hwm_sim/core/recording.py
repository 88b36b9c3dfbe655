"""The recorder's bookkeeping, without ROS: messages and drops per topic, and when a live bag
may open.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass
class TopicCount:
    """What arrived on one topic: ``dropped`` is None once gaps say nothing (several publishers)."""

    received: int = 0
    dropped: int | None = 0
    last_seq: int | None = None


class DropCounter:
    """Received messages and drops per topic, the drops from gaps in the publisher's
    sequence numbers (each reliable writer numbers its messages 1, 2, 3, ...)."""

    def __init__(self):
        self.topics: dict[str, TopicCount] = {}

    def add(self, topic: str, seq: int | None) -> None:
        """One message arrived on ``topic`` with publication sequence number ``seq`` (None if unknown)."""
        c = self.topics.setdefault(topic, TopicCount())
        c.received += 1
        if seq is None:
            return
        if c.last_seq is not None and c.dropped is not None:
            if seq > c.last_seq + 1:
                c.dropped += seq - c.last_seq - 1
            elif seq <= c.last_seq:
                c.dropped = None          # several publishers interleave: gaps say nothing
        c.last_seq = seq

    @property
    def received(self) -> int:
        return sum(c.received for c in self.topics.values())

    @property
    def dropped(self) -> int:
        """Drops over the topics where they can be told."""
        return sum(c.dropped for c in self.topics.values() if c.dropped)


class OpenGate:
    """When a live bag may open.  The bag starts at its first sample (or at the run's epoch
    from run_info, when that comes first), so it waits for run_info and a stamped sample; a
    run_info that beats the first sample must not pin the start to whatever the clock reads.
    ``timeout_s`` (wall) after the first of them arrived, it opens with what it has."""

    def __init__(self, timeout_s: float):
        self.timeout_ns = int(round(timeout_s * 1e9))
        self.first_arrival_ns: int | None = None

    def ready(self, now_ns: int, have_run_info: bool, have_data: bool, have_stamped: bool) -> bool:
        """Whether to open at wall time ``now_ns`` given what has arrived so far."""
        if not (have_run_info or have_data):
            return False
        if self.first_arrival_ns is None:
            self.first_arrival_ns = now_ns
        return (have_run_info and have_stamped) or now_ns - self.first_arrival_ns >= self.timeout_ns
