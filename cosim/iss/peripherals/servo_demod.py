"""A disk servo demodulator: head position latched at every servo mark.

Servo marks are embedded in the tracks (seed 000 §7.5.3: several hundred per revolution),
so with the spindle at ``spindle_rpm`` a mark passes under the head every

    period = clock_hz * 60 / (spindle_rpm * marks_per_rev)   CPU cycles,

a rational number. Mark k (k = 1, 2, ...) falls at cycle floor(k * clock_hz * 60 /
(rpm * marks)), computed in integer arithmetic from k, so the marks never drift from the
spindle however long the run (7200 rpm, 200 marks, 80 MHz: 3333 1/3 cycles, 24 kHz).

At each mark, with CR.EN set, the head position p (tracks, from the AnalogSource wired to
``SERVO0.position``) is latched: TRACK = the nearest track centre, floor(p + 1/2), and
PES = the position error from it, round((p - TRACK) * 65536), a signed 16.16 fraction of
a track in [-1/2, 1/2]. The track-ID logic is reduced to that (the seed calls it "a more or
less trivial digital model"). SR.MARK sets (SR.OVR too if MARK was still set: the firmware
missed a mark) and, with CR.IE, the interrupt is pended. Registers change only at marks,
so every access is untimed: reads need no exact-cycle replay.

The register words live in one ctypes record (``ServoRegisters``) that ``_servoregs.c``
serves in place: with the library built (and ``COSIM_FASTIO``/``COSIM_NATIVE_SERVO`` not
0), Unicorn calls C for this page, and word reads and SR clears, four a mark, never enter
Python (:meth:`ServoDemodulator.native_pages`). Python writes the same record at each
mark, so both paths see one state.

The marks themselves can be fired in C too: ``cosim.sync.native_turn`` sets
``native_turn`` when the head position comes from a plant the native ZOH runner holds,
and the native wake (:mod:`cosim.iss.native_wake`) then fires each mark as
:meth:`ServoDemodulator._on_mark` would while the core sleeps (:meth:`hand_to_wake`),
logging the samples until :meth:`take_back_from_wake` folds them in.

Registers (offsets from the base):
  0x00 CR      EN(0) IE(1)
  0x04 SR      MARK(0, W1C) OVR(1, W1C)
  0x08 TRACK   track number latched at the last mark (int32)
  0x0C PES     position error, 1/65536 track (int32)
  0x10 COUNT   marks since reset (whether latched or not)
  0x14 PERIOD  mark period in CPU cycles, rounded down (read-only)
  0x18 MARKS   marks per revolution (read-only)
  0x1C STAMP   cycle of the last latched mark, low 32 bits
"""

from __future__ import annotations

import ctypes
import math
from fractions import Fraction
from pathlib import Path
from typing import Any, NamedTuple

from cosim.iss.bus import PAGE_BYTES
from cosim.iss.peripherals.device import IrqLine, RegisterDevice
from cosim.iss.peripherals.ports import AnalogSource
from cosim.iss.raw_callbacks import NativeMmio, native_mmio
from cosim.iss.scheduler import CycleScheduler, ScheduledEvent
from cosim.iss.system.registers import Access, Register, RegisterBank
from cosim.iss.unicorn_calls import check_layouts, native_helper
from cosim.switches import switch_on

CR_EN, CR_IE = 1, 2
SR_MARK, SR_OVR = 1, 2
PES_ONE_TRACK = 1 << 16
CR, SR, TRACK, PES, COUNT, PERIOD, MARKS, STAMP = range(0, 0x20, 4)
WORD = 0xFFFFFFFF


class ServoRegisters(ctypes.Structure):
    """``sv_region`` of _servoregs.c: the register words, served in place."""

    _fields_ = (
        ("py_read", ctypes.c_void_p), ("py_write", ctypes.c_void_p),
        ("window", ctypes.c_uint64), ("words", ctypes.c_uint32 * 8),
        ("native_accesses", ctypes.c_uint64), ("python_accesses", ctypes.c_uint64),
    )


_library: list[ctypes.CDLL | None] = []


def native_library() -> ctypes.CDLL | None:
    """``_servoregs`` when built and not switched off (``COSIM_FASTIO=0`` or
    ``COSIM_NATIVE_SERVO=0``, read at each call), else None."""
    if not (switch_on("COSIM_FASTIO") and switch_on("COSIM_NATIVE_SERVO")):
        return None
    if not _library:
        library = native_helper(Path(__file__).resolve().parent, "_servoregs")
        if library is not None:
            check_layouts(library, "_servoregs.c", {"sv_sizeof_region": ServoRegisters})
        _library.append(library)
    return _library[0]


class ServoSample(NamedTuple):
    """One latched mark: its cycle, the head position (tracks) and the register values.

    A named tuple: one is made per mark, at a fraction of a frozen dataclass's cost.
    """

    cycle: int
    position_tracks: float
    track: int
    pes: int


class WakeMarks(NamedTuple):
    """What the native wake did with the marks it fired: the marks since reset and the
    last latch (TRACK, PES) it leaves, the samples (cycle, position, track, pes) it took,
    and the next mark's event (cycle, sequence)."""

    mark_count: int
    track: int
    pes: int
    samples: list[tuple[int, float, int, int]]
    next_cycle: int
    next_sequence: int


def latch(position_tracks: float) -> tuple[int, int]:
    """(TRACK, PES) for a head position in tracks: nearest centre and 16.16 error."""
    track = math.floor(position_tracks + 0.5)
    return track, round((position_tracks - track) * PES_ONE_TRACK)


class ServoDemodulator(RegisterDevice):
    """Servo marks from the spindle speed; ``source`` gives the head position in tracks."""

    def __init__(self, name: str, base: int, *, scheduler: CycleScheduler, irq: IrqLine | None,
                 source: AnalogSource, clock_hz: int, marks_per_rev: int = 200,
                 spindle_rpm: float = 7200.0, record: bool = True) -> None:
        if marks_per_rev <= 0 or not spindle_rpm > 0:
            raise ValueError(f"{name}: marks_per_rev and spindle_rpm must be positive, got "
                             f"{marks_per_rev} and {spindle_rpm}")
        self._scheduler = scheduler
        self._irq = irq
        self.source = source
        self.marks_per_rev = int(marks_per_rev)
        self.spindle_rpm = spindle_rpm
        # The exact period as a fraction: str() keeps a decimal rpm such as 5400.5 exact.
        self.period_cycles = Fraction(clock_hz * 60) / (Fraction(str(spindle_rpm))
                                                        * self.marks_per_rev)
        if self.period_cycles < 1:
            raise ValueError(f"{name}: marks closer than one CPU cycle")
        # The same fraction as two ints: Fraction arithmetic costs microseconds per mark.
        self._period_numerator = self.period_cycles.numerator
        self._period_denominator = self.period_cycles.denominator
        self._event_name = f"{name} mark"
        self.record = record
        self.samples: list[ServoSample] = []
        self._next: ScheduledEvent | None = None
        # The native mark (cosim.sync.native_turn), for the native wake to fire in C: an
        # object whose marks_fired() returns the WakeMarks C fired; None: none.
        self.native_turn: Any = None
        self._wake = False  # True while the native wake fires the marks
        self._withdrawn_head = False
        self.registers = ServoRegisters(window=base & (PAGE_BYTES - 1))
        self._words = self.registers.words
        self._init_state()
        super().__init__(name, base)
        self._words[PERIOD >> 2] = self.bank.values[PERIOD]
        self._words[MARKS >> 2] = self.bank.values[MARKS]
        self._schedule_next()

    def _init_state(self) -> None:
        self.count = 0
        self.track = 0
        self.pes = 0
        words = self._words
        for offset in (CR, SR, TRACK, PES, COUNT, STAMP):
            words[offset >> 2] = 0
        self.samples.clear()

    @property
    def sr(self) -> int:
        """SR's value (MARK, OVR)."""
        return int(self._words[SR >> 2])

    @sr.setter
    def sr(self, value: int) -> None:
        self._words[SR >> 2] = value

    @property
    def stamp(self) -> int:
        """The cycle of the last latched mark, low 32 bits."""
        return int(self._words[STAMP >> 2])

    def native_pages(self, page: int) -> NativeMmio | None:
        """The C callbacks and register record serving ``page`` (for Cpu.attach), or None:
        not this device's first page, or the library not built or switched off."""
        library = native_library()
        if library is None or page != self.base & ~(PAGE_BYTES - 1):
            return None
        return native_mmio(library.sv_mmio_read, library.sv_mmio_write, self.registers)

    def _build_bank(self) -> RegisterBank:
        words = self._words
        return RegisterBank(self.name, self.base, [
            Register("CR", CR, writable_mask=CR_EN | CR_IE, on_write=self._write_cr,
                     description="EN IE"),
            Register("SR", SR, Access.W1C, on_read=lambda _n: int(words[SR >> 2]),
                     on_write=self._write_sr, description="MARK OVR"),
            Register("TRACK", TRACK, Access.RO, on_read=lambda _n: int(words[TRACK >> 2]),
                     description="track latched at the last mark (int32)"),
            Register("PES", PES, Access.RO, on_read=lambda _n: int(words[PES >> 2]),
                     description="position error, 1/65536 track (int32)"),
            Register("COUNT", COUNT, Access.RO, on_read=lambda _n: int(words[COUNT >> 2]),
                     description="marks since reset"),
            Register("PERIOD", PERIOD, Access.RO, reset=math.floor(self.period_cycles),
                     description="mark period, CPU cycles (rounded down)"),
            Register("MARKS", MARKS, Access.RO, reset=self.marks_per_rev,
                     description="marks per revolution"),
            Register("STAMP", STAMP, Access.RO, on_read=lambda _n: int(words[STAMP >> 2]),
                     description="cycle of the last latched mark (low 32 bits)"),
        ])

    @property
    def irq_line(self) -> IrqLine | None:
        """The interrupt line a latched mark pends (with CR.IE), or None."""
        return self._irq

    @property
    def wake_event(self) -> ScheduledEvent | None:
        """The next mark's scheduled event (None while the native wake fires them)."""
        return None if self._wake else self._next

    def wake_capable(self) -> bool:
        """Whether the native wake could fire the next mark as :meth:`_on_mark` would: a
        native mark is attached and the mark is scheduled."""
        event = self._next
        return (self.native_turn is not None and not self._wake and event is not None
                and not event.cancelled and event.priority == 0 and self.native_turn.usable())

    def hand_to_wake(self) -> tuple[int, int] | None:
        """Let the native wake fire the marks from now on: the next mark is withdrawn
        from the scheduler, and its (cycle, sequence) returned; None when it cannot."""
        if not self.wake_capable():
            return None
        event = self._next
        assert event is not None
        self._withdrawn_head = self._scheduler.withdraw(event)
        self._wake = True
        return event.cycle, event.sequence

    def take_back_from_wake(self) -> None:
        """Fire the marks in Python again: fold in what the wake did (the count, the last
        latch, the samples) and put the next mark, as the wake planned it, back."""
        if not self._wake:
            return
        self._wake = False
        fired: WakeMarks = self.native_turn.marks_fired()
        self.count, self.track, self.pes = fired.mark_count, fired.track, fired.pes
        if self.record:
            self.samples += map(ServoSample._make, fired.samples)
        event = self._next
        if event is not None and self._withdrawn_head:
            self._next = self._scheduler.restore(event, fired.next_cycle, fired.next_sequence)
        else:
            self._next = self._scheduler.schedule_drawn(
                fired.next_cycle, fired.next_sequence, self._on_mark, self._event_name)

    def reset(self) -> None:
        """No marks seen, flags clear; the next mark one period after cycle 0."""
        self.take_back_from_wake()
        super().reset()
        self._init_state()
        self._schedule_next()

    def mark_cycle(self, k: int) -> int:
        """The CPU cycle of mark ``k`` (k >= 1): floor(k * period), exact."""
        return k * self._period_numerator // self._period_denominator

    def _schedule_next(self) -> None:
        if self._next is not None:
            self._next.cancel()  # harmless for the mark that just fired
        self._next = self._scheduler.schedule(self.mark_cycle(self.count + 1), self._on_mark,
                                              name=self._event_name)

    def _write_cr(self, _value: int, _now: int) -> None:
        self._words[CR >> 2] = self.bank.values[CR]

    def _write_sr(self, value: int, _now: int) -> None:
        self._words[SR >> 2] &= ~(value & (SR_MARK | SR_OVR))

    def _on_mark(self, cycle: int) -> None:
        self.count = count = self.count + 1
        words = self._words
        words[COUNT >> 2] = count & WORD
        cr = words[CR >> 2]
        if cr & CR_EN:
            position = float(self.source.sample_V(cycle))
            if not math.isfinite(position):
                raise ValueError(f"{self.name}: head position {position} at cycle {cycle}")
            # latch(), inline: this runs at every mark.
            self.track = track = math.floor(position + 0.5)
            self.pes = pes = round((position - track) * PES_ONE_TRACK)
            words[TRACK >> 2] = track & WORD
            words[PES >> 2] = pes & WORD
            words[STAMP >> 2] = cycle & WORD
            if self.record:
                self.samples.append(ServoSample(cycle, position, track, pes))
            sr = words[SR >> 2]
            words[SR >> 2] = sr | (SR_MARK | SR_OVR if sr & SR_MARK else SR_MARK)
            if cr & CR_IE and self._irq is not None:
                self._irq.pend()
        fired = self._next
        if fired is not None and not fired.cancelled and fired.cycle == cycle:
            # The handle that just fired, again (a new sequence number, as a new event's).
            self._scheduler.reschedule(fired, self.mark_cycle(count + 1))
        else:
            self._schedule_next()
