"""A small event queue in integer CPU cycles, with cancellable handles.

Events at the same cycle fire in a fixed order: by ``priority`` (lower first), then in the
order they were scheduled. This is SimPy's rule, and it keeps runs deterministic.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any


@dataclass(order=True)
class ScheduledEvent:
    """A handle to a scheduled callback; ``cancel()`` removes it without touching the heap."""

    cycle: int
    priority: int
    sequence: int
    action: Callable[[int], None] = field(compare=False)
    name: str = field(default="", compare=False)
    cancelled: bool = field(default=False, compare=False)

    def cancel(self) -> None:
        """Stop this event from firing."""
        self.cancelled = True


class CycleScheduler:
    """Callbacks due at absolute cycle counts."""

    def __init__(self) -> None:
        self._heap: list[ScheduledEvent] = []
        self._sequence = itertools.count()
        # A native fast path may have started something whose events only ``prepare()``
        # schedules: while ``native_pending.pending`` is set, it runs before any question.
        self.native_pending: Any = None
        self.prepare: Callable[[], None] | None = None

    def schedule(
        self, cycle: int, action: Callable[[int], None], *, priority: int = 0, name: str = ""
    ) -> ScheduledEvent:
        """Call ``action(cycle)`` when the clock reaches ``cycle``; returns the handle."""
        event = ScheduledEvent(cycle, priority, next(self._sequence), action, name)
        heapq.heappush(self._heap, event)
        return event

    def next_cycle(self) -> int | None:
        """The cycle of the earliest live event, or None when nothing is scheduled."""
        native = self.native_pending
        if native is not None and native.pending and self.prepare is not None:
            self.prepare()
        heap = self._heap
        while heap and heap[0].cancelled:
            heapq.heappop(heap)
        return heap[0].cycle if heap else None

    def fire_due(self, now_cycles: int) -> int:
        """Run every live event due at or before ``now_cycles``, in order; returns how many."""
        native = self.native_pending
        if native is not None and native.pending and self.prepare is not None:
            self.prepare()
        fired = 0
        heap = self._heap
        while heap and heap[0].cycle <= now_cycles:
            event = heapq.heappop(heap)
            if not event.cancelled:
                event.action(event.cycle)
                fired += 1
        return fired

    def clear(self) -> None:
        """Drop every event."""
        self._heap.clear()
