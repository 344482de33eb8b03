"""The NVIC's bookkeeping: which exceptions are enabled, pending and active, and who wins.

Priorities follow the ARMv7-M architecture manual (B1.5.4, "Exception priorities and
preemption"): lower numbers win, Reset/NMI/HardFault are fixed at -3/-2/-1, and PRIGROUP
splits the 8-bit priority into a group part (which preempts) and a subpriority (which only
orders pending exceptions).
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any


class Exc(enum.IntEnum):
    """Architectural exception numbers (IPSR values); external IRQ n is 16 + n."""

    RESET = 1
    NMI = 2
    HARDFAULT = 3
    MEMMANAGE = 4
    BUSFAULT = 5
    USAGEFAULT = 6
    SVCALL = 11
    DEBUGMONITOR = 12
    PENDSV = 14
    SYSTICK = 15


FIRST_EXTERNAL = 16
FIXED_PRIORITIES = {Exc.RESET: -3, Exc.NMI: -2, Exc.HARDFAULT: -1}
THREAD_PRIORITY = 256  # execution priority with nothing active and no mask: below any exception
# SHCSR enable bits for the configurable faults; a disabled fault escalates to HardFault.
FAULT_ENABLE_BITS = {Exc.MEMMANAGE: 16, Exc.BUSFAULT: 17, Exc.USAGEFAULT: 18}


def exception_name(number: int) -> str:
    """A readable name for an exception number (``SysTick``, ``IRQ3``)."""
    if number >= FIRST_EXTERNAL:
        return f"IRQ{number - FIRST_EXTERNAL}"
    try:
        return {Exc.SVCALL: "SVCall", Exc.PENDSV: "PendSV", Exc.SYSTICK: "SysTick"}.get(
            Exc(number), Exc(number).name.title()
        )
    except ValueError:
        return f"exception {number}"


@dataclass
class ExceptionState:
    """Enable, pending, active and priority state of every exception."""

    external_irqs: int
    priority_bits: int
    priorities: dict[int, int] = field(default_factory=dict)  # 8-bit register values
    enabled_irqs: set[int] = field(default_factory=set)  # external IRQ numbers (0-based)
    pending: set[int] = field(default_factory=set)  # exception numbers
    active: list[int] = field(default_factory=list)  # exception numbers, oldest first
    prigroup: int = 0
    shcsr: int = 0
    # Called with (exception number, True on entry / False on exit) when someone traces.
    observer: Callable[[int, bool], None] | None = None
    # The native return hook's record (cosim.iss.fast_return): a pend tells it to leave
    # returns to Python for the rest of the run, a tail-chain may follow.
    native_pending_flag: Any = None

    def reset(self) -> None:
        """Everything disabled, nothing pending or active, priorities 0."""
        self.priorities.clear()
        self.enabled_irqs.clear()
        self.pending.clear()
        self.active.clear()
        self.prigroup = 0
        self.shcsr = 0

    @property
    def number_of_exceptions(self) -> int:
        """System exceptions plus external IRQs."""
        return FIRST_EXTERNAL + self.external_irqs

    @property
    def priority_mask(self) -> int:
        """The implemented (top) bits of an 8-bit priority field."""
        return (0xFF << (8 - self.priority_bits)) & 0xFF

    def set_priority(self, number: int, value: int) -> None:
        """Set a configurable exception's 8-bit priority (unimplemented low bits read 0)."""
        if number not in FIXED_PRIORITIES:
            self.priorities[number] = value & self.priority_mask

    def priority(self, number: int) -> int:
        """The full priority of an exception (fixed ones are negative)."""
        fixed = FIXED_PRIORITIES.get(number)  # type: ignore[call-overload]
        return fixed if fixed is not None else self.priorities.get(number, 0)

    def group_priority(self, priority: int) -> int:
        """The preempting part of a priority under the current PRIGROUP."""
        if priority < 0:
            return priority
        return priority & ~((2 << self.prigroup) - 1) & 0xFF

    def is_enabled(self, number: int) -> bool:
        """Whether a pending exception of this number may be taken."""
        if number >= FIRST_EXTERNAL:
            return (number - FIRST_EXTERNAL) in self.enabled_irqs
        bit = FAULT_ENABLE_BITS.get(number)  # type: ignore[call-overload]
        return bit is None or bool(self.shcsr & (1 << bit))

    def execution_priority(self, primask: int, basepri: int, faultmask: int) -> int:
        """The current execution priority (ARMv7-M B1.5.4), given the mask registers."""
        priority = THREAD_PRIORITY
        for number in self.active:
            priority = min(priority, self.group_priority(self.priority(number)))
        if basepri and basepri & self.priority_mask:  # (BASEPRI 0: no property call)
            priority = min(priority, self.group_priority(basepri & self.priority_mask))
        if primask & 1:
            priority = min(priority, 0)
        if faultmask & 1:
            priority = min(priority, -1)
        return priority

    def highest_pending(self) -> int | None:
        """The enabled pending exception that would be taken first, or None."""
        pending = self.pending
        if len(pending) == 1:  # the usual case: it is the one, if it may be taken
            for number in pending:
                return number if self.is_enabled(number) else None
        best: tuple[int, int, int] | None = None
        for number in self.pending:
            if not self.is_enabled(number):
                continue
            priority = self.priority(number)
            key = (self.group_priority(priority), priority, number)
            if best is None or key < best:
                best = key
        return None if best is None else best[2]

    def preempting(self, primask: int, basepri: int, faultmask: int) -> int | None:
        """The pending exception that preempts now, or None."""
        number = self.highest_pending()
        if number is None:
            return None
        current = self.execution_priority(primask, basepri, faultmask)
        return number if self.group_priority(self.priority(number)) < current else None

    def pend(self, number: int) -> None:
        """Mark an exception pending."""
        self.pending.add(number)
        if self.native_pending_flag is not None:
            self.native_pending_flag.nothing_pending = 0

    def activate(self, number: int) -> None:
        """The exception is taken: pending becomes active."""
        self.pending.discard(number)
        self.active.append(number)
        if self.observer is not None:
            self.observer(number, True)

    def deactivate(self, number: int) -> None:
        """The exception returns."""
        if number in self.active:
            self.active.remove(number)
            if self.observer is not None:
                self.observer(number, False)

    def rettobase(self) -> bool:
        """ICSR.RETTOBASE: at most one exception is active."""
        return len(self.active) <= 1
