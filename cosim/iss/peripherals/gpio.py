"""A 16-pin GPIO port with input, output and alternate modes and edge interrupts.

Inputs are pushed in by whoever drives the pins (a plant event, a stimulus) with
:meth:`GpioPort.set_input`, at the exact cycle the level changes. Output writes are timed,
so a pin changes at the cycle of the store that changed it.

A native path (cosim.sync.fastgpio) may serve BSRR and ODR stores: it keeps MODER, ODR
and the driven levels in its record (``native``) and logs the pin changes that observers
declared with a ``foldable_pins`` mask; :meth:`GpioPort.flush_native` folds them in before
any Python access, so observers see every change, at its cycle and in order.

Registers (offsets from the base):
  0x00 MODER  2 bits per pin: 00 input, 01 output, 10 alternate function
  0x04 IDR    input levels (read-only; output pins read back their driven level)
  0x08 ODR    output levels
  0x0C BSRR   write: bits 0-15 set, bits 16-31 reset the matching ODR bits
  0x10 IMR    edge interrupt mask
  0x14 RTSR   rising-edge trigger
  0x18 FTSR   falling-edge trigger
  0x1C PR     pending edges (write 1 to clear)
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Any

from cosim.iss.peripherals.device import IrqLine, NativeServedDevice
from cosim.iss.peripherals.ports import UNCONNECTED, DigitalSink
from cosim.iss.system.registers import Access, Register, RegisterBank

PINS = 16
MODE_INPUT, MODE_OUTPUT, MODE_ALTERNATE = 0, 1, 2
Observer = Callable[[int, int, bool], None]


class _Observers(list[Observer]):
    """A port's observers; a change tells the port (a native path may depend on them)."""

    def __init__(self, changed: Callable[[], None]) -> None:
        super().__init__()
        self._changed = changed

    def append(self, observer: Observer) -> None:
        """Add an observer."""
        super().append(observer)
        self._changed()

    def extend(self, observers: Iterable[Observer]) -> None:
        """Add observers."""
        super().extend(observers)
        self._changed()

    def insert(self, index: Any, observer: Observer) -> None:
        """Add an observer at ``index``."""
        super().insert(index, observer)
        self._changed()

    def remove(self, observer: Observer) -> None:
        """Remove an observer."""
        super().remove(observer)
        self._changed()

    def clear(self) -> None:
        """Remove every observer."""
        super().clear()
        self._changed()


class _Sinks(list[DigitalSink]):
    """A port's pin sinks; replacing one tells the port (a native path holds a copy)."""

    def __init__(self, sinks: Iterable[DigitalSink], replaced: Callable[[], None]) -> None:
        super().__init__(sinks)
        self._replaced = replaced

    def __setitem__(self, index: Any, sink: Any) -> None:
        super().__setitem__(index, sink)
        self._replaced()


class GpioPort(NativeServedDevice):
    """One port; ``sinks[n]`` receives pin n's level while it is an output."""

    def __init__(self, name: str, base: int, *, irq: IrqLine | None,
                 sinks: Sequence[DigitalSink] | None = None) -> None:
        self._irq = irq
        self.sinks: list[DigitalSink] = _Sinks(sinks if sinks else [UNCONNECTED] * PINS,
                                               self._sinks_replaced)
        self._sinks_as_served = True  # the sinks the native path was given are these
        self.input_levels = 0
        self._driven_odr = 0  # ODR as last driven, to find the pins a write changes
        self.edges: list[tuple[int, int, bool]] = []  # (cycle, pin, level) of input edges
        # Called with (cycle, pin, level) whenever a pin's level changes, when traced. An
        # observer with a ``foldable_pins`` mask may be called later, in order, for the
        # changes of those pins (the native path logs them); any other rules the native
        # path out.
        self.observers: list[Observer] = _Observers(self.update_native)
        self._native_runner: Any = None
        super().__init__(name, base)

    def _build_bank(self) -> RegisterBank:
        return RegisterBank(self.name, self.base, [
            Register("MODER", 0x00, description="2 bits per pin: input, output, alternate"),
            Register("IDR", 0x04, Access.RO, on_read=self._read_idr, description="levels"),
            Register("ODR", 0x08, writable_mask=0xFFFF, on_write=self._write_odr,
                     timed=True, description="output levels"),
            Register("BSRR", 0x0C, Access.WO, on_write=self._write_bsrr, timed=True,
                     description="set (0-15) / reset (16-31) output bits"),
            Register("IMR", 0x10, writable_mask=0xFFFF, description="edge interrupt mask"),
            Register("RTSR", 0x14, writable_mask=0xFFFF, description="rising-edge trigger"),
            Register("FTSR", 0x18, writable_mask=0xFFFF, description="falling-edge trigger"),
            Register("PR", 0x1C, Access.W1C, description="pending edges"),
        ])

    def reset(self) -> None:
        """All pins inputs, nothing pending; the input levels stay as driven."""
        if self.native is not None:
            self.flush_native()
        super().reset()
        self._driven_odr = 0
        self.edges.clear()
        self._push_native()

    # --- the native path ------------------------------------------------------------

    def serve_natively(self, record: Any, runner: Any) -> None:
        """Let a native path serve the output writes with ``record`` (its port state),
        driving ``runner``'s plant (whose ``is_native`` and ``on_commit`` say whether C
        may commit it)."""
        self.native = record
        self._native_runner = runner
        self._push_native()
        self.update_native()

    def update_native(self) -> None:
        """Tell the native record whether it may serve writes, and which pins it logs."""
        record = self.native
        if record is None:
            return
        self.flush_native()
        runner = self._native_runner
        masks = [getattr(observer, "foldable_pins", None) for observer in self.observers]
        ok = self._sinks_as_served and runner is not None and runner.is_native and \
            None not in masks and \
            all(getattr(listener, "foldable", False) for listener in runner.on_commit)
        observed = 0
        for mask in masks:
            observed |= mask or 0
        record.observed = observed & 0xFFFF
        record.ok = int(ok)

    def _sinks_replaced(self) -> None:
        # The native path drives the sinks it was given: Python serves from now on.
        self._sinks_as_served = False
        self.update_native()

    def flush_native(self) -> None:
        """Fold in what the native path did: ODR, the driven levels, the pin changes."""
        record = self.native
        if not record.dirty:
            return
        record.dirty = 0
        self.bank.values[0x08] = int(record.odr)
        self._driven_odr = int(record.driven_odr)
        if record.bsrr_written:   # (write-only: read as 0, but stored as the bank stores it)
            record.bsrr_written = 0
            self.bank.values[0x0C] = int(record.bsrr)
        count = int(record.log_len)
        if count:
            record.log_len = 0
            cycles, changes = record.log_cycles[:count], record.log_changes[:count]
            for cycle, change in zip(cycles, changes, strict=True):
                pin, level = change & 0xFF, bool(change >> 8)
                for observer in self.observers:
                    observer(cycle, pin, level)

    def _push_native(self) -> None:
        record = self.native
        if record is not None:
            record.moder = self.bank.values[0x00]
            record.odr = self.bank.values[0x08]
            record.driven_odr = self._driven_odr & 0xFFFF

    def write(self, address: int, size_bytes: int, value: int, now_cycles: int) -> None:
        """A software write (the native record then holds the registers as written)."""
        super().write(address, size_bytes, value, now_cycles)
        self._push_native()

    # --- the pins -------------------------------------------------------------------

    def mode(self, pin: int) -> int:
        """The pin's mode: MODE_INPUT, MODE_OUTPUT or MODE_ALTERNATE."""
        return (self.bank.values[0x00] >> (2 * pin)) & 3

    def output_level(self, pin: int) -> bool:
        """The level the port drives on ``pin`` (meaningful for outputs)."""
        if self.native is not None:
            self.flush_native()
        return bool(self.bank.values[0x08] & (1 << pin))

    def _read_idr(self, _now: int) -> int:
        value = 0
        for pin in range(PINS):
            if self.mode(pin) == MODE_OUTPUT:
                level = self.output_level(pin)
            else:
                level = bool(self.input_levels & (1 << pin))
            value |= int(level) << pin
        return value

    def _write_odr(self, value: int, now_cycles: int) -> None:
        self._drive(value, now_cycles)

    def _write_bsrr(self, value: int, now_cycles: int) -> None:
        new = (self.bank.values[0x08] | (value & 0xFFFF)) & ~(value >> 16) & 0xFFFF
        self.bank.values[0x08] = new
        self._drive(new, now_cycles)

    def _drive(self, new: int, now_cycles: int) -> None:
        changed = self._driven_odr ^ new
        self._driven_odr = new
        for pin in range(PINS):
            bit = 1 << pin
            if changed & bit and self.mode(pin) == MODE_OUTPUT:
                self.sinks[pin].drive_level(now_cycles, bool(new & bit))
                for observer in self.observers:
                    observer(now_cycles, pin, bool(new & bit))

    def set_input(self, pin: int, level: bool, now_cycles: int) -> None:
        """Drive input ``pin`` to ``level`` at ``now_cycles``; edges may interrupt."""
        if self.native is not None:
            self.flush_native()  # an observer sees the changes in order of their cycles
        bit = 1 << pin
        old = bool(self.input_levels & bit)
        if old == level:
            return
        self.input_levels = (self.input_levels | bit) if level else (self.input_levels & ~bit)
        self.edges.append((now_cycles, pin, level))
        for observer in self.observers:
            observer(now_cycles, pin, level)
        trigger = self.bank.values[0x14 if level else 0x18] & bit
        if trigger and self.bank.values[0x10] & bit:
            self.bank.values[0x1C] |= bit
            if self._irq is not None:
                self._irq.pend()
