"""A small event queue in integer CPU cycles, with cancellable handles.

Events at the same cycle fire in a fixed order: by ``priority`` (lower first), then in the
order they were scheduled. This is SimPy's rule, and it keeps runs deterministic.
"""

from __future__ import annotations

import ctypes
import heapq
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

_NO_DUE = 2**64 - 1  # native_due.due_cycle when no native event is due


@dataclass(order=True)
class ScheduledEvent:
    """A handle to a scheduled callback; ``cancel()`` removes it without touching the heap."""

    cycle: int
    priority: int
    sequence: int
    action: Callable[[int], None] = field(compare=False)
    name: str = field(default="", compare=False)
    cancelled: bool = field(default=False, compare=False)
    quiet: bool = field(default=False, compare=False)  # a sleeping core sleeps past it

    def cancel(self) -> None:
        """Stop this event from firing."""
        self.cancelled = True


class CycleScheduler:
    """Callbacks due at absolute cycle counts."""

    def __init__(self) -> None:
        # (cycle, priority, sequence, event): tuples compare in C, where the handles'
        # dataclass order would call Python for every comparison of a heap operation.
        # Sequences are unique, so a comparison never reaches the event.
        self._heap: list[tuple[int, int, int, ScheduledEvent]] = []
        # The order of events at one cycle; native code draws from it too (see below).
        self.sequence_counter = ctypes.c_uint64(0)
        # A native fast path (its state record) may have started something whose events
        # only ``prepare()`` schedules: while ``native_pending.pending`` is set, it runs
        # before any question. And it keeps one event itself (an ADC conversion ending in
        # C) at ``due_cycle`` (priority 0, ``due_sequence``), run by ``complete_native()``
        # in its turn; it pends no interrupt, so a sleeping core may sleep past it.
        self.native_pending: Any = None
        self.prepare: Callable[[], None] | None = None
        self.complete_native: Callable[[], None] = lambda: None
        # The same completion as (C function address, its argument), for native code that
        # serves the scheduler's turns itself (cosim.iss.native_wake); None: none.
        self.native_complete: tuple[int, int] | None = None
        # Native code that plans events of its own (a timer's compare served in C,
        # cosim.sync.fastregs) sets ``adopt_flag``; ``adopt()`` puts them in the heap, with
        # the sequences they drew, before the scheduler answers anything. None: no such code.
        self.adopt_flag: Any = None
        self.adopt: Callable[[], None] = lambda: None

    def schedule(
        self, cycle: int, action: Callable[[int], None], *, priority: int = 0, name: str = ""
    ) -> ScheduledEvent:
        """Call ``action(cycle)`` when the clock reaches ``cycle``; returns the handle."""
        counter = self.sequence_counter
        sequence = counter.value
        counter.value = sequence + 1
        event = ScheduledEvent(cycle, priority, sequence, action, name)
        heapq.heappush(self._heap, (cycle, priority, sequence, event))
        return event

    def schedule_quiet(self, cycle: int, action: Callable[[int], None], *, priority: int = 0,
                       name: str = "") -> ScheduledEvent:
        """As :meth:`schedule`, for an action that only observes (a trace sample): it
        fires in its place among the events, and stops a running core at its cycle, but
        a sleeping core sleeps past it (``next_cycle(waking=True)`` skips it) and it runs
        in the turn of the next event that wakes the core, with that cycle's clock."""
        event = self.schedule(cycle, action, priority=priority, name=name)
        event.quiet = True
        return event

    def reschedule(self, event: ScheduledEvent, cycle: int) -> ScheduledEvent:
        """Schedule a fired ``event`` again at ``cycle`` (its action, name and priority),
        as :meth:`schedule` would a new one: a periodic source saves building a handle."""
        counter = self.sequence_counter
        event.sequence = counter.value
        counter.value = event.sequence + 1
        event.cycle = cycle
        heapq.heappush(self._heap, (cycle, event.priority, event.sequence, event))
        return event

    def schedule_drawn(self, cycle: int, sequence: int, action: Callable[[int], None],
                       name: str = "") -> ScheduledEvent:
        """Schedule, at priority 0, an event whose ``sequence`` was drawn earlier (by
        native code): it keeps its place among the events of its cycle."""
        event = ScheduledEvent(cycle, 0, sequence, action, name)
        heapq.heappush(self._heap, (cycle, 0, sequence, event))
        return event

    def head(self) -> tuple[int, int, int, ScheduledEvent] | None:
        """The earliest live event's ``(cycle, priority, sequence, event)``, or None (the
        native one not counted)."""
        self._adopt_native()
        heap = self._heap
        while heap and heap[0][3].cancelled:
            heapq.heappop(heap)
        return heap[0] if heap else None

    def withdraw(self, event: ScheduledEvent) -> bool:
        """Take ``event`` out of the queue (native code serves it for a while): True when
        it was the head and left the heap, so :meth:`restore` may reuse it; else it is
        cancelled in place."""
        heap = self._heap
        if heap and heap[0][3] is event:
            heapq.heappop(heap)
            return True
        event.cancel()
        return False

    def restore(self, event: ScheduledEvent, cycle: int, sequence: int) -> ScheduledEvent:
        """Put a withdrawn ``event`` (its action, name and priority) back at ``cycle``
        with ``sequence``, drawn while native code served it."""
        event.cycle, event.sequence, event.cancelled = cycle, sequence, False
        heapq.heappush(self._heap, (cycle, event.priority, sequence, event))
        return event

    def next_cycle(self, waking: bool = False) -> int | None:
        """The cycle of the earliest live event, or None when nothing is scheduled;
        ``waking``: the earliest that can wake a sleeping core (the native event only
        when nothing else is left)."""
        native = self.native_pending
        if native is not None and native.pending and self.prepare is not None:
            self.prepare()
        self._adopt_native()
        heap = self._heap
        while heap and heap[0][3].cancelled:
            heapq.heappop(heap)
        upcoming = heap[0][0] if heap else None
        if waking and heap and heap[0][3].quiet:
            upcoming = self._first_waking(heap[0][0])
        if native is not None:
            due = native.due_cycle
            if due != _NO_DUE and (upcoming is None or (due < upcoming and not waking)):
                return int(due)
        return upcoming

    def _first_waking(self, quiet_cycle: int) -> int:
        """The earliest live event that is not quiet, else the earliest quiet one (a core
        with nothing else to wake it sleeps to that, as it would with any event)."""
        best = -1
        for cycle, _priority, _sequence, event in self._heap:   # (a handful of events)
            if (best < 0 or cycle < best) and not event.quiet and not event.cancelled:
                best = cycle
        return quiet_cycle if best < 0 else best

    def fire_due(self, now_cycles: int) -> int:
        """Run every live event due at or before ``now_cycles``, in order; returns how many."""
        native = self.native_pending
        if native is not None and native.pending and self.prepare is not None:
            self.prepare()
        self._adopt_native()
        fired = 0
        heap = self._heap
        while True:
            if native is not None:
                due = native.due_cycle
                # (A 3-tuple against the head's 4: the sequences differ, so the event
                # itself is never compared.)
                if due <= now_cycles and (not heap or (due, 0, native.due_sequence) < heap[0]):
                    self.complete_native()  # its turn among the events of its cycle
                    fired += 1
                    continue
            if not heap or heap[0][0] > now_cycles:
                return fired
            event = heapq.heappop(heap)[3]
            if not event.cancelled:
                event.action(event.cycle)
                fired += 1

    def live_events(self) -> int:
        """How many scheduled events are not cancelled (the native one not counted)."""
        self._adopt_native()
        return sum(not entry[3].cancelled for entry in self._heap)

    def _adopt_native(self) -> None:
        # The events native code planned (``adopt_flag``, see __init__) join the heap.
        adopt = self.adopt_flag
        if adopt is not None and adopt.value:
            self.adopt()

    def clear(self) -> None:
        """Drop every event."""
        self._heap.clear()
