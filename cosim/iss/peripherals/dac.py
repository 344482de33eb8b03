"""A 12-bit DAC driving a plant input.

Registers: 0x00 CR EN(0); 0x04 DR the 12-bit code (a timed write: the output changes at
the exact cycle of the store, or ``settling_cycles`` later when settling is modelled).

Fault options, all off by default (seed 000 §7.5.6: timing problems in the serial link
between the controller and the motion-control circuit it commands):

- ``update_delay_cycles``: every update takes effect that many cycles late, on top of
  ``settling_cycles`` (a slow or congested link). Updates keep their order.
- ``drop_every``: every Nth accepted write (the Nth, 2Nth, ...) is lost.
- ``drop_probability`` with ``seed``: each accepted write is lost with that probability,
  drawn from a generator seeded per instance (reseeded at reset).

A lost write leaves the output at its previous value; ``dropped`` lists them.

With no fault option, a DR write can be served natively (:mod:`cosim.sync.fastio` sets
``native``): the output code, the count of accepted writes and the (cycle, volts) log
then live in the native record until :meth:`flush_native` folds them in, which every
Python access, ``writes`` and a reset do first. :mod:`cosim.sync.native_turn` sets a
record of the same fields when its C code applies the DR stores to a native ZOH plant.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from cosim.iss.peripherals.device import NativeServedDevice
from cosim.iss.peripherals.ports import AnalogSink
from cosim.iss.scheduler import CycleScheduler, ScheduledEvent
from cosim.iss.system.registers import Access, Register, RegisterBank

FULL_SCALE = 4095


class Dac(NativeServedDevice):
    """The DAC; ``sink`` receives the output voltage."""

    def __init__(self, name: str, base: int, *, scheduler: CycleScheduler, sink: AnalogSink,
                 reference_V: float = 3.3, settling_cycles: int = 0,
                 update_delay_cycles: int = 0, drop_every: int = 0,
                 drop_probability: float = 0.0, seed: int = 0) -> None:
        if update_delay_cycles < 0 or settling_cycles < 0 or drop_every < 0:
            raise ValueError(f"{name}: settling_cycles, update_delay_cycles and drop_every "
                             "must be >= 0")
        if not 0.0 <= drop_probability <= 1.0:
            raise ValueError(f"{name}: drop_probability must be in [0, 1], "
                             f"got {drop_probability}")
        self._scheduler = scheduler
        self.sink = sink
        self.reference_V = reference_V
        self.settling_cycles = settling_cycles
        self.update_delay_cycles = update_delay_cycles
        self.drop_every = drop_every
        self.drop_probability = drop_probability
        self._seed = seed
        self._rng = np.random.default_rng(seed)
        self._writes: list[tuple[int, float]] = []  # (cycle the output changed, volts)
        self.dropped: list[tuple[int, int]] = []  # (cycle of the lost write, code)
        self._accepted = 0
        self._pending: list[ScheduledEvent] = []
        self.native: Any = None  # a FastIoDac while the native path serves DR
        super().__init__(name, base)

    @property
    def has_faults(self) -> bool:
        """Whether any timing fault or settling is modelled (the native path has none)."""
        return bool(self.settling_cycles or self.update_delay_cycles or self.drop_every
                    or self.drop_probability)

    @property
    def writes(self) -> list[tuple[int, float]]:
        """(cycle the output changed, volts) of every update so far."""
        if self.native is not None:
            self.flush_native()
        return self._writes

    def flush_native(self) -> None:
        """Fold what the native path did (DR, accepted writes, the log) into this object."""
        native = self.native
        if native.accepted:
            self._accepted += native.accepted
            native.accepted = 0
            self.bank.values[0x04] = native.code
        count = native.log_len
        if count:
            self._writes += zip(native.log_cycles[:count], native.log_volts[:count],
                                strict=True)
            native.log_len = 0

    def _write_cr(self, value: int, _now: int) -> None:
        if self.native is not None:
            self.native.enabled = value & 1

    def _build_bank(self) -> RegisterBank:
        return RegisterBank(self.name, self.base, [
            Register("CR", 0x00, writable_mask=0x1, on_write=self._write_cr,
                     description="EN"),
            Register("DR", 0x04, writable_mask=0xFFF, on_write=self._write_dr, timed=True,
                     description="output code, 12 bits"),
        ])

    def reset(self) -> None:
        """Disabled, output code 0, fault generator reseeded, pending updates dropped."""
        super().reset()
        if self.native is not None:
            self.native.accepted = self.native.log_len = 0
            self.native.enabled = self.native.code = 0
        self._writes.clear()
        self.dropped.clear()
        self._accepted = 0
        self._rng = np.random.default_rng(self._seed)
        for event in self._pending:
            event.cancel()
        self._pending.clear()

    def volts_for(self, code: int) -> float:
        """The output voltage for a 12-bit code."""
        return code / FULL_SCALE * self.reference_V

    def _lost(self) -> bool:
        self._accepted += 1
        if self.drop_every and self._accepted % self.drop_every == 0:
            return True
        # Drawn only when the option is on, so enabling drop_every alone changes nothing else.
        return bool(self.drop_probability) and float(self._rng.random()) < self.drop_probability

    def _write_dr(self, value: int, now_cycles: int) -> None:
        if not self.bank.values[0x00] & 1:
            return
        code = value & FULL_SCALE
        if self._lost():
            self.dropped.append((now_cycles, code))
            return
        volts = self.volts_for(code)
        delay = self.settling_cycles + self.update_delay_cycles
        if delay:
            self._pending = [e for e in self._pending if not e.cancelled and e.cycle > now_cycles]
            self._pending.append(self._scheduler.schedule(
                now_cycles + delay, lambda cycle: self._drive(cycle, volts),
                name=f"{self.name} settled"))
        else:
            self._drive(now_cycles, volts)

    def direct_dr_store(self) -> Callable[[int, int], None] | None:
        """A function ``(value, cycle)`` applying a word store to DR at ``cycle`` as
        ``write(base + 4, 4, value, cycle)`` applies it, in one call instead of five layers
        (for :mod:`cosim.sync.timed_writes`, which times the store in C); None when this
        DAC's write or DR handling is not the plain one (a subclass, a wrapped ``write``,
        another DR register), which that path then calls as before."""
        register = self.bank.registers.get(0x04)
        if (type(self).write is not Dac.write or type(self)._write_dr is not Dac._write_dr
                or type(self).volts_for is not Dac.volts_for or "write" in vars(self)
                or register is None or register.access is not Access.RW
                or register.on_write != self._write_dr):
            return None
        values, mask = self.bank.values, register.writable_mask

        def store(value: int, cycle: int) -> None:
            if self.native is not None or self.has_faults:
                self.write(self.base + 0x04, 4, value, cycle)
                return
            stored = value & mask
            values[0x04] = stored | (values[0x04] & ~mask)
            if not values[0x00] & 1:
                return
            # _write_dr, _lost and _drive without faults: the same state, the same order.
            self._accepted += 1
            volts = (stored & FULL_SCALE) / FULL_SCALE * self.reference_V
            self._writes.append((cycle, volts))
            self.sink.drive_V(cycle, volts)

        return store

    def _drive(self, cycle: int, volts: float) -> None:
        self.writes.append((cycle, volts))  # (after what the native path logged)
        self.sink.drive_V(cycle, volts)
