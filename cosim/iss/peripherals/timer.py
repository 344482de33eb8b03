"""An up-counting timer with a prescaler, an auto-reload value, an update IRQ and one
compare channel.

The counter is an anchor, not a loop: its value follows from the cycle count, and each
overflow is one scheduled event. Period = (PSC + 1) * (ARR + 1) CPU cycles. The counter
is 32 bits wide (ARR, CNT and CCR1 take 32-bit values; ARR resets to 0xFFFF, so firmware
that never writes more than 16 bits sees a 16-bit timer); the prescaler is 16 bits.

Compare channel 1: CC1IF sets, and with CC1IE the IRQ pends, at the cycle the counter
changes to CCR1 (a CCR1 above ARR never matches; a CCR1 equal to the count at the write
matches one period later). The match is one scheduled event, scheduled only while
DIER.CC1IE is set: a timer whose compare is unused costs no event (with CC1IE clear,
CC1IF does not set). Armed with CCR1 = the cycle of a deadline on a free-running counter
at PSC 0, the channel is a one-write alarm with cycle resolution.

Registers: 0x00 CR EN(0); 0x04 PSC; 0x08 ARR; 0x0C CNT (timed read/write);
0x10 SR UIF(0) CC1IF(1), write 1 to clear; 0x14 DIER UIE(0) CC1IE(1); 0x18 CCR1 (timed).

An SR clear can be served natively (:mod:`cosim.sync.fastio` sets ``native``): the
bits cleared wait in the native record until :meth:`flush_native` applies them, which
every Python access and every flag the timer sets do first (clears and sets keep their
order). While the native wake (:mod:`cosim.iss.native_wake`) serves the overflows, its
record holds SR, the anchor and the update cycles: :meth:`flush_native` reads them back,
and a write takes the overflow back from it first.

CNT reads can be served natively too (:mod:`cosim.sync.fasttimer` sets
``counter_mirror``): the mirror holds the anchor, PSC, ARR and CR.EN, which this class
writes there at every change (:meth:`mirror_count`); while the native wake holds the
overflows it moves the anchor itself, so the mirror is marked stale until it hands them
back.

CCR1 word writes can be served natively too (:mod:`cosim.sync.fastregs`, with ``alarm``
set): C plans the match as :meth:`_schedule_match` does, from the mirror, DIER.CC1IE and
the next overflow's cycle, which :meth:`_mirror_alarm` writes there at every change, and
the scheduler has the timer adopt it (:meth:`adopt_native_match`) before it answers.
"""

from __future__ import annotations

from typing import Any

from cosim.iss.peripherals.device import IrqLine, RegisterDevice
from cosim.iss.scheduler import CycleScheduler, ScheduledEvent
from cosim.iss.system.registers import Access, Register, RegisterBank

CR, PSC, ARR, CNT, SR, DIER, CCR1 = 0x00, 0x04, 0x08, 0x0C, 0x10, 0x14, 0x18
SR_UIF, SR_CC1IF = 0x1, 0x2
DIER_UIE, DIER_CC1IE = 0x1, 0x2
HEADER_BITS = [("CR_EN", 1), ("SR_UIF", SR_UIF), ("SR_CC1IF", SR_CC1IF),
               ("DIER_UIE", DIER_UIE), ("DIER_CC1IE", DIER_CC1IE)]
_COUNTING_REGISTERS = (CR, PSC, ARR, CNT)
_COUNTER_MASK = 0xFFFFFFFF
_NONE = 2**64 - 1  # no overflow planned, for the native alarm


class BasicTimer(RegisterDevice):
    """A periodic interrupt source counting CPU cycles through a prescaler."""

    def __init__(self, name: str, base: int, *, scheduler: CycleScheduler,
                 irq: IrqLine | None) -> None:
        self._scheduler = scheduler
        self._irq = irq
        self._anchor_cycle = 0
        self._anchor_count = 0
        self._overflow: ScheduledEvent | None = None
        self._match: ScheduledEvent | None = None
        self._updates: list[int] = []  # cycles of update events
        self.matches: list[int] = []  # cycles of compare matches
        self.native: Any = None  # a FastIoW1c while the native path serves SR clears
        self.wake: Any = None  # a WakeTimerRecord while the native wake serves overflows
        self.counter_mirror: Any = None  # a TimerMirror while CNT reads are served natively
        self.alarm: Any = None  # the same TimerMirror while CCR1 writes are served natively
        self._withdrawn_head = False  # the wake's overflow left the heap (it may return)
        # Event names formatted once, not at every overflow.
        self._update_name, self._compare_name = f"{name} update", f"{name} compare"
        super().__init__(name, base)

    @property
    def updates(self) -> list[int]:
        """Cycles of update events so far."""
        if self.wake is not None:
            self._pull_wake(self.wake)
        return self._updates

    def flush_native(self) -> None:
        """Apply what the native paths did: the CCR1 write's match, the wake's overflows,
        then the SR clears."""
        alarm = self.alarm
        if alarm is not None and (alarm.match_new or alarm.wake_held):
            if alarm.wake_held:
                self.take_alarm_back()  # (Python looks: the wake gets it back, and returns)
            self.adopt_native_match()
        record = self.wake
        if record is not None:
            self._pull_wake(record)
        native = self.native
        if native is not None and native.pending_clear:
            self.bank.values[SR] &= ~native.pending_clear
            native.pending_clear = 0
            if record is not None:
                record.sr = self.bank.values[SR]

    # --- the native alarm ---------------------------------------------------------

    def serve_alarm(self, record: Any) -> None:
        """Let C serve CCR1 word writes through ``record`` (a ``TimerMirror``)."""
        self.alarm = record
        record.match_new = 0
        self._mirror_alarm()

    def adopt_native_match(self) -> None:
        """Take in the last CCR1 write C served: the value, and the match it planned as
        :meth:`_schedule_match` would have (its sequence drawn at the write)."""
        record = self.alarm
        if record is None or not record.match_new:
            return
        record.match_new = 0
        match = self._match
        if match is not None:
            match.cancel()
            self._match = None
        self.bank.values[CCR1] = record.ccr1
        if record.match_live:
            self._match = self._scheduler.schedule_drawn(
                record.match_cycle, record.match_sequence, self._on_match, self._compare_name)

    @property
    def match_event(self) -> ScheduledEvent | None:
        """The scheduled event of the next compare match (None: none planned)."""
        return self._match

    def lend_alarm(self) -> int | None:
        """Lend the compare match and SR to the native wake (through ``alarm``): the match
        leaves the scheduler, and C fires it as :meth:`_on_match` would. Returns the
        exception number a match pends (-1: none), or None when it cannot be lent."""
        record = self.alarm
        if record is None or self.wake is not None or not record.alarm_ok or \
                not self.bank.values[DIER] & DIER_CC1IE:
            return None
        self.flush_native()   # (a match C planned is adopted first)
        match = self._match
        record.match_live = 0
        record.wake_cycle = _NONE
        if match is not None and not match.cancelled:
            self._scheduler.withdraw(match)
            record.match_live, record.match_sequence = 1, match.sequence
            record.match_cycle = record.wake_cycle = match.cycle
        self._match = None
        record.ccr1, record.match_new = self.bank.values[CCR1], 1
        record.sr, record.match_log_len, record.wake_held = self.bank.values[SR], 0, 1
        irq = self._irq
        record.wake_irq = -1 if irq is None else 16 + irq.number
        return int(record.wake_irq)

    def take_alarm_back(self) -> None:
        """Fold in what the native wake did with the lent match: the matches it fired, SR,
        and the match left planned (adopted)."""
        record = self.alarm
        if record is None or not record.wake_held:
            return
        record.wake_held = 0
        count = record.match_log_len
        if count:
            self.matches += record.match_log[:count]
            record.match_log_len = 0
        self.bank.values[SR] = record.sr
        self.adopt_native_match()

    def _mirror_alarm(self) -> None:
        record = self.alarm
        if record is None:
            return
        overflow = self._overflow
        record.overflow_cycle = _NONE if overflow is None else overflow.cycle
        record.cc1ie = self.bank.values[DIER] & DIER_CC1IE
        record.alarm_ok = int(self.wake is None)

    # --- the native wake ------------------------------------------------------------

    @property
    def overflow_event(self) -> ScheduledEvent | None:
        """The scheduled event of the next overflow (None while stopped)."""
        return self._overflow

    @property
    def irq_line(self) -> IrqLine | None:
        """The NVIC line an update pends (None: none)."""
        return self._irq

    def wake_capable(self) -> bool:
        """Whether the native wake could serve the next overflow as :meth:`_on_overflow`
        would: running, compare interrupt off, SR clears served natively."""
        values, overflow = self.bank.values, self._overflow
        return not (self.native is None or overflow is None or overflow.cancelled or
                    self._match is not None or values[DIER] & DIER_CC1IE or
                    not values[CR] & 1)

    def hand_to_wake(self, record: Any) -> bool:
        """Let the native wake serve the overflows from now on, if it can serve them as
        :meth:`_on_overflow` would (running, no compare interrupt, SR clears served
        natively): fills ``record`` (SR, the period, the event, the IRQ to pend as an
        exception number) and withdraws the event from the scheduler."""
        if not self.wake_capable():
            return False
        values, overflow = self.bank.values, self._overflow
        assert overflow is not None
        if self.wake is not None:
            self._pull_wake(self.wake)
        # (SR clears still waiting stay in the native record: the wake applies them at
        # the next overflow, as _on_overflow does, and a Python access as flush_native.)
        record.owned, record.sr, record.overflowed, record.log_len = 1, values[SR], 0, 0
        irq = self._irq
        record.irq = 16 + irq.number if values[DIER] & DIER_UIE and irq is not None else -1
        record.period_cycles = (values[ARR] + 1) * (values[PSC] + 1)
        record.next_cycle, record.next_sequence = overflow.cycle, overflow.sequence
        self._withdrawn_head = self._scheduler.withdraw(overflow)
        self.wake = record
        if self.counter_mirror is not None:
            self.counter_mirror.count_ok = 0  # the wake moves the anchor now
        self._mirror_alarm()
        return True

    def take_back_from_wake(self) -> None:
        """Serve the overflows in Python again: fold the wake's work in and put the next
        overflow, as the wake planned it, back in the scheduler."""
        record = self.wake
        if record is None:
            return
        self._pull_wake(record)
        self.wake = None
        record.owned = 0
        overflow = self._overflow
        if overflow is not None and self._withdrawn_head:
            self._overflow = self._scheduler.restore(overflow, record.next_cycle,
                                                     record.next_sequence)
        else:
            self._overflow = self._scheduler.schedule_drawn(
                record.next_cycle, record.next_sequence, self._on_overflow, self._update_name)
        self.mirror_count()
        self._mirror_alarm()

    def mirror_count(self) -> None:
        """Write the counter's anchor, PSC, ARR and CR.EN to the native CNT reads' mirror
        (valid only while the native wake does not hold the overflows)."""
        mirror = self.counter_mirror
        if mirror is None:
            return
        values = self.bank.values
        mirror.enabled, mirror.psc, mirror.arr = values[CR] & 1, values[PSC], values[ARR]
        mirror.anchor_cycle, mirror.anchor_count = self._anchor_cycle, self._anchor_count
        mirror.count_ok = int(self.wake is None)

    def _pull_wake(self, record: Any) -> None:
        count = record.log_len
        if count:
            self._updates += record.log_cycles[:count]
            record.log_len = 0
        if record.overflowed:
            self._anchor_cycle, self._anchor_count = record.anchor_cycle, 0
            record.overflowed = 0
        self.bank.values[SR] = record.sr

    def read(self, address: int, size_bytes: int, now_cycles: int) -> int:
        """A software read."""
        self.flush_native()
        return super().read(address, size_bytes, now_cycles)

    def peek(self, address: int, now_cycles: int) -> int:
        """A register's value without read side effects."""
        self.flush_native()
        return super().peek(address, now_cycles)

    def dump(self, now_cycles: int) -> list[tuple[str, int, int]]:
        """``(register, address, value)`` of every readable register."""
        self.flush_native()
        return super().dump(now_cycles)

    def _build_bank(self) -> RegisterBank:
        return RegisterBank(self.name, self.base, [
            Register("CR", CR, writable_mask=0x1, timed=True, description="EN"),
            Register("PSC", PSC, writable_mask=0xFFFF, timed=True,
                     description="prescaler: counts every PSC+1 cycles"),
            Register("ARR", ARR, writable_mask=_COUNTER_MASK, reset=0xFFFF, timed=True,
                     description="auto-reload"),
            Register("CNT", CNT, writable_mask=_COUNTER_MASK, on_read=self.count_at,
                     timed=True, description="counter"),
            Register("SR", SR, Access.W1C, writable_mask=SR_UIF | SR_CC1IF,
                     description="UIF: update (overflow) flag, CC1IF: compare 1 flag"),
            # Timed: enabling the compare decides whether a match at this instant is past.
            Register("DIER", DIER, writable_mask=DIER_UIE | DIER_CC1IE, timed=True,
                     description="UIE: update interrupt, CC1IE: compare 1 interrupt"),
            Register("CCR1", CCR1, writable_mask=_COUNTER_MASK, timed=True,
                     description="compare 1: CC1IF when the counter changes to it"),
        ])

    def reset(self) -> None:
        """Stopped at 0."""
        self.take_alarm_back()
        self.take_back_from_wake()
        if self.native is not None:
            self.native.pending_clear = 0
        super().reset()
        for event in (self._overflow, self._match):
            if event is not None:
                event.cancel()
        self._overflow = self._match = None
        self._anchor_cycle = self._anchor_count = 0
        self._updates.clear()
        self.matches.clear()
        self.mirror_count()
        if self.alarm is not None:
            self.alarm.match_new = 0  # (its match went with the rest)
            self._mirror_alarm()

    @property
    def enabled(self) -> bool:
        """CR.EN."""
        return bool(self.bank.values[CR] & 1)

    @property
    def period_cycles(self) -> int:
        """CPU cycles between update events."""
        return (self.bank.values[PSC] + 1) * (self.bank.values[ARR] + 1)

    def count_at(self, now_cycles: int) -> int:
        """CNT at ``now_cycles``."""
        if not self.enabled:
            return self._anchor_count
        ticks = (now_cycles - self._anchor_cycle) // (self.bank.values[PSC] + 1)
        return (self._anchor_count + ticks) % (self.bank.values[ARR] + 1)

    def write(self, address: int, size_bytes: int, value: int, now_cycles: int) -> None:
        """A software write. CR, PSC, ARR and CNT re-anchor the counter at the count it
        had, keeping the prescaler's phase; SR leaves the counting alone; DIER and CCR1
        re-plan the compare match."""
        offset = address - self.base
        if offset == CCR1 and size_bytes == 4 and self.wake is None:
            # Every delay() arms the alarm: the bank's word write and flush_native inline.
            native, alarm = self.native, self.alarm
            if (native is not None and native.pending_clear) or \
                    (alarm is not None and alarm.match_new):
                self.flush_native()
            self.bank.values[CCR1] = value & _COUNTER_MASK
            self._schedule_match(now_cycles)
            return
        self.take_back_from_wake()
        self.flush_native()
        if offset not in _COUNTING_REGISTERS:
            super().write(address, size_bytes, value, now_cycles)
            if offset in (DIER, CCR1):
                self._schedule_match(now_cycles)
                self._mirror_alarm()
            return
        was_enabled = self.enabled
        count = self.count_at(now_cycles)
        # The current count began at the last prescaler tick, not at the write.
        tick_start = now_cycles - (now_cycles - self._anchor_cycle) % \
            (self.bank.values[PSC] + 1) if was_enabled else now_cycles
        super().write(address, size_bytes, value, now_cycles)
        if offset == CNT:
            count, tick_start = self.bank.values[CNT], now_cycles
        self._anchor_count = count
        self._anchor_cycle = tick_start
        self.mirror_count()
        self._schedule()
        self._schedule_match(now_cycles)
        self._mirror_alarm()

    def _schedule(self) -> None:
        if self._overflow is not None:
            self._overflow.cancel()
            self._overflow = None
        if not self.enabled:
            return
        prescale = self.bank.values[PSC] + 1
        remaining_counts = self.bank.values[ARR] + 1 - self._anchor_count
        self._overflow = self._scheduler.schedule(
            self._anchor_cycle + remaining_counts * prescale, self._on_overflow,
            name=self._update_name)

    def _on_overflow(self, cycle: int) -> None:
        # Every wake of a periodic loop comes here: _schedule's work is done inline (the
        # timer is enabled, or this event would have been cancelled).
        self._updates.append(cycle)
        native, values = self.native, self.bank.values
        if native is not None and native.pending_clear:  # flush_native, inline
            values[SR] &= ~native.pending_clear
            native.pending_clear = 0
        values[SR] |= SR_UIF
        if values[DIER] & DIER_UIE and self._irq is not None:
            self._irq.pend()
        self._anchor_cycle = cycle
        self._anchor_count = 0
        if self.counter_mirror is not None:
            self.mirror_count()
        fired, next_cycle = self._overflow, cycle + (values[ARR] + 1) * (values[PSC] + 1)
        if fired is not None and fired.cycle == cycle and not fired.cancelled:
            self._overflow = self._scheduler.reschedule(fired, next_cycle)  # (just popped)
        else:
            self._overflow = self._scheduler.schedule(next_cycle, self._on_overflow,
                                                      name=self._update_name)
        if values[DIER] & DIER_CC1IE:
            if values[CCR1] == 0:
                self._on_match(cycle)     # the counter changes to 0 right here
            else:
                self._schedule_match(cycle)
        if self.alarm is not None:
            self._mirror_alarm()

    def next_match_cycle(self, now_cycles: int) -> int | None:
        """The first cycle after ``now_cycles`` at which the counter changes to CCR1, or
        None (stopped, or CCR1 above ARR)."""
        values = self.bank.values
        target, top = values[CCR1], values[ARR]
        if not self.enabled or target > top:
            return None
        prescale = values[PSC] + 1
        count = self.count_at(now_cycles)
        tick_start = now_cycles - (now_cycles - self._anchor_cycle) % prescale
        counts = (target - count) % (top + 1) or top + 1
        return tick_start + counts * prescale

    def _schedule_match(self, now_cycles: int) -> None:
        """Schedule the next match if it comes before the next overflow; a later one is
        planned at that overflow (a match of 0 is the overflow itself). So a match leaves
        no event for the next period behind, which the next CCR1 write would cancel: a
        cancelled event stays in the scheduler's heap until its cycle, and an alarm per
        step would pile up thousands of them a period ahead."""
        match = self._match
        if match is not None:
            match.cancel()
            self._match = None
        values = self.bank.values
        target, top = values[CCR1], values[ARR]
        if not values[DIER] & DIER_CC1IE or target == 0:
            return
        if not values[CR] & 1 or target > top:  # next_match_cycle, inline
            cycle = None
        else:
            prescale = values[PSC] + 1
            elapsed = now_cycles - self._anchor_cycle
            count = (self._anchor_count + elapsed // prescale) % (top + 1)
            cycle = now_cycles - elapsed % prescale + ((target - count) % (top + 1) or top + 1) \
                * prescale
        overflow = self._overflow
        if cycle is not None and (overflow is None or cycle < overflow.cycle):
            self._match = self._scheduler.schedule(cycle, self._on_match,
                                                   name=self._compare_name)

    def _on_match(self, cycle: int) -> None:
        self.matches.append(cycle)
        self.flush_native()
        self.bank.values[SR] |= SR_CC1IF
        if self._irq is not None:
            self._irq.pend()
        self._match = None
