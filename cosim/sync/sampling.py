"""The periodic trace samples (``reg.*``, ``fw.*``): one scheduled event per sample, but
none while the core sleeps and nothing can change what the samples read.

A sample only observes, so its event is quiet (``CycleScheduler.schedule_quiet``): it
stops a running core at its cycle, but a sleeping core sleeps past it, and it runs in its
place among the events in the turn of the event that wakes the core. Before that nothing
has run that it could see: memory is as the core left it, and a register is read at the
sample's own cycle, after the events before it.

Firmware variables change only while the core executes. A sample that finds the core
asleep therefore knows every later sample up to the next scheduled event (the earliest
instant anything can wake the core, and the events of that cycle run before it does)
would read the same words: it schedules the next event at the last of those ticks, and
the ticks in between are recorded, with the values read then, when that event fires, or
when the run ends or someone reads the trace first (:meth:`PeriodicSampler.catch_up`,
which then samples tick by tick again). Every tick is recorded exactly as one event per
tick records it. Registers (``reg.*``) can change while the core sleeps (a counter), so
with any of them every tick is an event.

Limit: a caller that drives the CPU itself (``Cpu.run`` without ``Simulation.run``) and
changes guest memory in between, while the core sleeps across skipped ticks, would see
the new value at those ticks; ``Simulation.run`` catches up at its end, before any such
change.
"""

from __future__ import annotations

from cosim.iss.cpu import Cpu
from cosim.iss.scheduler import ScheduledEvent
from cosim.sync.recording import Recorder


class PeriodicSampler:
    """Records ``recorder``'s periodic channels every ``period_cycles`` from a start."""

    # The reference, in tests: False and False give one plain event per tick.
    skip_while_asleep = True
    quiet_events = True

    def __init__(self, recorder: Recorder, cpu: Cpu, period_cycles: int) -> None:
        self._recorder = recorder
        self._cpu = cpu
        self._scheduler = cpu.scheduler
        self._period = period_cycles
        self._event: ScheduledEvent | None = None
        # Skipped ticks still to record: range(held_from, held_until, period), or none.
        self._held_from: int | None = None
        self._held_until = 0

    def start(self, first_cycle: int) -> None:
        """Sample at ``first_cycle`` and every period after (after a reset, too)."""
        self._held_from = None
        self._event = self._schedule(first_cycle)

    def _schedule(self, cycle: int) -> ScheduledEvent:
        schedule = self._scheduler.schedule_quiet if self.quiet_events else \
            self._scheduler.schedule
        return schedule(cycle, self._fire, name="trace sample")

    def _fire(self, cycle: int) -> None:
        if self._held_from is not None:
            self._record_held(cycle)
        recorder = self._recorder
        recorder.sample(cycle)
        period = self._period
        next_cycle = cycle + period
        if self.skip_while_asleep and recorder.memory_only and self._cpu.sleeping:
            upcoming = self._scheduler.next_cycle()
            if upcoming is not None and upcoming >= next_cycle + period:
                last = cycle + (upcoming - cycle) // period * period
                self._held_from, self._held_until = next_cycle, last
                next_cycle = last
        event = self._event
        # The fired handle again (quiet or not, as it was): no new one per sample.
        self._event = self._scheduler.reschedule(event, next_cycle) if event is not None \
            else self._schedule(next_cycle)

    def _record_held(self, now_cycles: int) -> None:
        """Record the skipped ticks up to ``now_cycles``."""
        held_from = self._held_from
        if held_from is None:
            return
        end = min(now_cycles + 1, self._held_until)
        ticks = range(held_from, end, self._period)
        if ticks:
            self._recorder.sample_held(ticks)
            held_from = ticks[-1] + self._period
        self._held_from = held_from if held_from < self._held_until else None

    def catch_up(self, now_cycles: int) -> None:
        """Record the skipped ticks up to ``now_cycles`` and sample every tick after it
        again (the run stops here: what happens next is not known)."""
        if self._held_from is None:
            return
        self._record_held(now_cycles)
        held_from = self._held_from
        if held_from is not None and self._event is not None:
            self._event.cancel()
            self._held_from = None
            self._event = self._schedule(held_from)
