"""Common shape of a register-bank peripheral: a name, a base address, an IRQ line."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from cosim.iss.system.registers import RegisterBank


@dataclass
class IrqLine:
    """An NVIC input: ``pend()`` sets external interrupt ``number`` pending."""

    number: int
    pend_exception: Callable[[int], None]

    def pend(self) -> None:
        """Assert the interrupt (edge semantics: the NVIC latches it as pending)."""
        self.pend_exception(16 + self.number)


class RegisterDevice:
    """A peripheral whose registers are one declarative :class:`RegisterBank`."""

    size_bytes = 0x400

    def __init__(self, name: str, base: int) -> None:
        self.name = name
        self.base = base
        self.bank = self._build_bank()

    def _build_bank(self) -> RegisterBank:
        raise NotImplementedError

    def regions(self) -> list[tuple[int, int]]:
        """One window of ``size_bytes`` at ``base``."""
        return [(self.base, self.size_bytes)]

    def decodes(self, address: int) -> bool:
        """True when a register lives at ``address``."""
        offset = address - self.base
        return 0 <= offset < self.size_bytes and self.bank.decodes(offset)

    def is_timed(self, address: int, is_write: bool) -> bool:
        """Whether the register's effect depends on the exact instant."""
        return self.bank.is_timed(address - self.base)

    def read(self, address: int, size_bytes: int, now_cycles: int) -> int:
        """A software read."""
        return self.bank.read(address - self.base, size_bytes, now_cycles)

    def write(self, address: int, size_bytes: int, value: int, now_cycles: int) -> None:
        """A software write."""
        self.bank.write(address - self.base, size_bytes, value, now_cycles)

    def peek(self, address: int, now_cycles: int) -> int:
        """A register's value without read side effects."""
        return self.bank.peek(address - self.base, now_cycles)

    def dump(self, now_cycles: int) -> list[tuple[str, int, int]]:
        """``(register, address, value)`` of every readable register."""
        return self.bank.dump(now_cycles)

    def reset(self) -> None:
        """Registers to their reset values; subclasses also clear their own state."""
        self.bank.reset()

    def register_map(self) -> list[tuple[str, int, str]]:
        """``(name, offset, description)`` of every register, for headers and docs."""
        return [(r.name, r.offset, r.description) for r in self.bank.registers.values()]


class NativeServedDevice(RegisterDevice):
    """A register device some of whose accesses a native path may serve
    (:mod:`cosim.sync.fastio` sets ``native``, its record). What the native path did waits
    in that record until :meth:`flush_native` folds it in, which every Python access does
    first, so Python always sees the device as if it had served everything itself."""

    native: Any = None

    def flush_native(self) -> None:
        """Fold the native record into this object (``native`` is set)."""
        raise NotImplementedError

    def read(self, address: int, size_bytes: int, now_cycles: int) -> int:
        """A software read."""
        if self.native is not None:
            self.flush_native()
        return super().read(address, size_bytes, now_cycles)

    def write(self, address: int, size_bytes: int, value: int, now_cycles: int) -> None:
        """A software write."""
        if self.native is not None:
            self.flush_native()
        super().write(address, size_bytes, value, now_cycles)

    def peek(self, address: int, now_cycles: int) -> int:
        """A register's value without read side effects."""
        if self.native is not None:
            self.flush_native()
        return super().peek(address, now_cycles)

    def dump(self, now_cycles: int) -> list[tuple[str, int, int]]:
        """``(register, address, value)`` of every readable register."""
        if self.native is not None:
            self.flush_native()
        return super().dump(now_cycles)
