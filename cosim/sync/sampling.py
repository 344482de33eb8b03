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

With the native wake (:mod:`cosim.iss.native_wake`) the ticks can be its events too: a
:class:`SampleSource` lends the sampler's event to it for a call, and ``_sampletick.c``
fires each tick the wake reaches with the core asleep, recording the sample through
:meth:`Recorder.sample` and planning the next tick as :meth:`PeriodicSampler._fire` does
(``COSIM_WAKE_SAMPLES=0``: the wake returns to Python at each sample event).
"""

from __future__ import annotations

import ctypes
from pathlib import Path
from typing import Any

from cosim.iss.cpu import Cpu
from cosim.iss.scheduler import ScheduledEvent
from cosim.iss.unicorn_calls import check_layouts, native_helper
from cosim.switches import switch_on
from cosim.sync.recording import Recorder

WAKE_SAMPLES_ENV_VAR = "COSIM_WAKE_SAMPLES"  # "0": no samples in the native wake
_u64 = ctypes.c_uint64
_SAMPLE = ctypes.CFUNCTYPE(ctypes.c_int32, ctypes.c_uint64, ctypes.c_uint64, ctypes.c_uint64)
_NONE = 2**64 - 1  # _sampletick.c's ST_NONE
# SampleTickRecord's fields the wake reads: the next tick's cycle and sequence, draws, held
_SOURCE_FIELDS = ("next_cycle", "next_sequence", "draws", "owned")


class SampleTickRecord(ctypes.Structure):
    """``st_sampler`` of _sampletick.c."""

    _fields_ = (("next_cycle", _u64), ("next_sequence", _u64), ("period_cycles", _u64),
                ("draws", _u64), ("owned", ctypes.c_uint32), ("failed", ctypes.c_uint32),
                ("hold", ctypes.c_uint32), ("reserved", ctypes.c_uint32),
                ("held_from", _u64), ("held_until", _u64), ("sample", ctypes.c_void_p))


def _sampletick_library() -> ctypes.CDLL | None:
    library = native_helper(Path(__file__).resolve().parent, "_sampletick")
    if library is not None:
        check_layouts(library, "_sampletick.c", {"st_sizeof_sampler": SampleTickRecord})
    return library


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
        wake = getattr(cpu, "wake", None)
        if wake is not None and recorder.memory_only and switch_on(WAKE_SAMPLES_ENV_VAR):
            library = _sampletick_library()
            if library is not None:
                wake.sources.append(SampleSource(self, library))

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


class SampleSource:
    """The sampler's event, lent to the native wake (its ``sources``) for a call: C fires
    the ticks it reaches while the core sleeps, each recorded by :meth:`Recorder.sample`."""

    def __init__(self, sampler: PeriodicSampler, library: ctypes.CDLL) -> None:
        self.name = "trace samples"
        self._sampler = sampler
        self._record = record = SampleTickRecord(period_cycles=sampler._period)
        self._callback = _SAMPLE(self._sample)
        record.sample = ctypes.cast(self._callback, ctypes.c_void_p).value
        self._fire = ctypes.cast(library.st_fire, ctypes.c_void_p).value or 0
        self._event: ScheduledEvent | None = None
        self._popped = False
        self._error: BaseException | None = None
        self._kept = library

    def _sample(self, held_from: int, held: int, cycle: int) -> int:
        try:
            recorder = self._sampler._recorder
            if held:  # (with memory as it is now, as PeriodicSampler._record_held does)
                period = self._sampler._period
                recorder.sample_held(range(held_from, held_from + held * period, period))
            recorder.sample(cycle)
        except BaseException as error:  # (raised again by take_back, in Python)
            self._error = error
            return 1
        return 0

    def serves(self, event: Any) -> bool:
        """Whether ``event`` is the sampler's, which the wake can fire."""
        sampler = self._sampler
        return event is sampler._event and sampler._recorder.memory_only

    def hand_over(self, source: Any) -> bool:
        """Lend the sampler's event, in ``source`` (a WakeSourceRecord), with the ticks it
        holds (C records them when Python would: at the next tick)."""
        sampler = self._sampler
        event = sampler._event
        if event is None or event.cancelled or not sampler._recorder.memory_only:
            return False
        record = self._record
        record.next_cycle, record.next_sequence = event.cycle, event.sequence
        record.period_cycles, record.owned, record.failed = sampler._period, 1, 0
        record.hold = int(sampler.skip_while_asleep)
        held_from = sampler._held_from
        record.held_from = _NONE if held_from is None else held_from
        record.held_until, sampler._held_from = sampler._held_until, None
        self._event, self._popped = event, sampler._scheduler.withdraw(event)
        sampler._event = None
        source.lend(record, self._fire, _SOURCE_FIELDS, -1, quiet=event.quiet)
        return True

    def take_back(self) -> None:
        """Put the next tick's event back in the scheduler, where C planned it, and the
        ticks C holds back in the sampler; raise what the sample callback raised (the
        event then is gone, as when PeriodicSampler._fire raises)."""
        event, record, sampler = self._event, self._record, self._sampler
        if event is None:
            return
        self._event, record.owned = None, 0
        held_from = int(record.held_from)
        sampler._held_from = None if held_from == _NONE else held_from
        sampler._held_until = int(record.held_until)
        scheduler = sampler._scheduler
        if record.failed:
            pass  # (withdrawn: out of the heap, or cancelled in it)
        elif self._popped:
            sampler._event = scheduler.restore(event, record.next_cycle, record.next_sequence)
        else:
            restored = scheduler.schedule_drawn(record.next_cycle, record.next_sequence,
                                                sampler._fire, event.name)
            restored.quiet = event.quiet
            sampler._event = restored
        error, self._error = self._error, None
        if error is not None:
            raise error
