"""A 12-bit successive-approximation ADC with several channels.

Sample-and-hold happens at the instant a conversion starts (an exact, timed write of
CR.START, or the end of the previous conversion in scan and continuous modes); the result
appears ``conversion_cycles`` later with SR.EOC and, if enabled, an interrupt. Noise and
offset are optional and drawn from a generator seeded per instance.

Registers (offsets from the base):
  0x00 CR       EN(0) START(1, write 1) CONT(2) SCAN(3) EOCIE(4) EOSIE(5)
  0x04 SR       EOC(0, W1C) BUSY(1, RO) OVR(2, W1C) EOS(3, W1C)
  0x08 CHSEL    channel converted in single mode
  0x0C SCANMASK channels converted in scan mode, lowest first
  0x10 DR       last result (12 bits); reading clears EOC
  0x14 CONVTIME conversion time in CPU cycles (read-only)
  0x20+4n DATAn last result of channel n

A single-mode conversion start, and SR and DR reads, can be served natively
(:mod:`cosim.sync.fastio` sets ``native``): SR, CHSEL and a copy of DR then live in the
native record, and a start it made (cycle,
channel, volts sampled) waits there until :meth:`flush_native` schedules its end of
conversion, which the scheduler and every Python access do first.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

from cosim.iss.peripherals.device import IrqLine, NativeServedDevice, RegisterDevice
from cosim.iss.peripherals.ports import AnalogSource
from cosim.iss.scheduler import CycleScheduler, ScheduledEvent
from cosim.iss.system.registers import Access, Register, RegisterBank

CR_EN, CR_START, CR_CONT, CR_SCAN, CR_EOCIE, CR_EOSIE = (1 << i for i in range(6))
SR_EOC, SR_BUSY, SR_OVR, SR_EOS = 1, 2, 4, 8
FULL_SCALE = 4095
NO_DUE = 2**64 - 1  # the fast path's due_cycle when no conversion ends in C


class AdcSample(NamedTuple):
    """One conversion: when it sampled, what the input was and what code it gave.

    A named tuple: one is made per conversion, at a fraction of a frozen dataclass's cost.
    """

    cycle: int
    channel: int
    input_V: float
    code: int


class _Registers:
    """SR and CHSEL of an ADC the native path does not serve."""

    sr = 0
    chsel = 0


class Adc(NativeServedDevice):
    """The ADC; ``sources[n]`` is the input of channel n."""

    def __init__(self, name: str, base: int, *, scheduler: CycleScheduler, irq: IrqLine | None,
                 sources: Sequence[AnalogSource], conversion_cycles: int,
                 reference_V: float = 3.3, noise_V_rms: float = 0.0, offset_V: float = 0.0,
                 seed: int = 0) -> None:
        self._scheduler = scheduler
        self._irq = irq
        self.sources = list(sources)
        self.conversion_cycles = conversion_cycles
        self.reference_V = reference_V
        self.noise_V_rms = noise_V_rms
        self.offset_V = offset_V
        self._seed = seed
        self._rng = np.random.default_rng(seed)
        # SR lives here, or in the native record (a FastIoAdc) while the native path serves.
        self._registers: Any = _Registers()
        self.native: Any = None
        self._fast_state: Any = None
        self._native_address = 0
        self.sr = 0
        self.results = [0] * len(self.sources)
        self._samples: list[AdcSample] = []
        self._sequence: list[int] = []
        self._held: tuple[int, int, float] | None = None  # (cycle, channel, volts)
        self._pending: ScheduledEvent | None = None
        self._eoc_name = f"{name} EOC"  # formatted once, not at every conversion
        super().__init__(name, base)

    def _build_bank(self) -> RegisterBank:
        registers = [
            Register("CR", 0x00, writable_mask=0x3F, on_write=self._write_cr, timed=True,
                     description="EN START CONT SCAN EOCIE EOSIE"),
            Register("SR", 0x04, on_read=lambda _n: self.sr, on_write=self._write_sr,
                     description="EOC BUSY OVR EOS"),
            Register("CHSEL", 0x08, writable_mask=0x1F, on_write=self._write_chsel,
                     description="single-mode channel"),
            Register("SCANMASK", 0x0C, writable_mask=0xFFFF, description="scan channels"),
            Register("DR", 0x10, Access.RO, on_read=self._read_dr, description="last result",
                     on_peek=lambda _n: self.bank.values[0x10]),
            Register("CONVTIME", 0x14, Access.RO, reset=self.conversion_cycles,
                     description="conversion time, CPU cycles"),
        ]
        registers += [Register(f"DATA{n}", 0x20 + 4 * n, Access.RO,
                               on_read=self._result_reader(n),
                               description=f"last result of channel {n}")
                      for n in range(len(self.sources))]
        return RegisterBank(self.name, self.base, registers)

    @property
    def sr(self) -> int:
        """The status register's value."""
        value: int = self._registers.sr
        return value

    @sr.setter
    def sr(self, value: int) -> None:
        self._registers.sr = value

    def serve_natively(self, native: Any, state: Any) -> None:
        """Keep SR and CHSEL in ``native`` (a FastIoAdc) from now on; ``state`` (the fast
        path's record) holds the conversion that may end in C."""
        native.sr, native.chsel = self.sr, self.bank.values[0x08]
        native.dr = self.bank.values[0x10]
        self._registers = self.native = native
        self._fast_state = state
        self._native_address = ctypes.addressof(native)

    @property
    def samples(self) -> list[AdcSample]:
        """Every conversion so far, in order."""
        if self.native is not None:
            self.flush_native()
        return self._samples

    def _ending_in_c(self) -> bool:
        state = self._fast_state
        return bool(state.due_adc == self._native_address and state.due_cycle != NO_DUE)

    def _hand_to_scheduler(self) -> None:
        # A write may change what the conversion's end does: the scheduler ends it, in
        # the place among the events of its cycle it was given at its start.
        native, state = self.native, self._fast_state
        self._sequence = []
        self._held = (native.start_cycle, native.start_channel, native.start_volts)
        self._pending = self._scheduler.schedule_drawn(
            state.due_cycle, state.due_sequence, self._complete, name=self._eoc_name)
        state.due_cycle, state.due_adc = NO_DUE, None

    def flush_native(self) -> None:
        """Fold what the native path did into this object: CR's value, a conversion it
        started (whose end is scheduled here) and those it ended."""
        native = self.native
        count = native.log_len
        if count:
            self._samples += map(AdcSample, native.log_cycles[:count],
                                 native.log_channels[:count], native.log_volts[:count],
                                 native.log_codes[:count])
            native.log_len = 0
            self.bank.values[0x10] = native.dr
            self.results[:] = native.results[: len(self.results)]
        if native.cr_dirty:
            self.bank.values[0x00] = native.cr
            native.cr_dirty = 0
        if native.start_pending:
            native.start_pending = 0
            cycle = native.start_cycle
            self._sequence = []
            self._held = (cycle, native.start_channel, native.start_volts)
            self._pending = self._scheduler.schedule(cycle + self.conversion_cycles,
                                                     self._complete, name=self._eoc_name)

    def write(self, address: int, size_bytes: int, value: int, now_cycles: int) -> None:
        """A software write."""
        if self.native is not None:
            self.flush_native()
            if self._ending_in_c():
                self._hand_to_scheduler()
        RegisterDevice.write(self, address, size_bytes, value, now_cycles)

    def _write_chsel(self, value: int, _now: int) -> None:
        self._registers.chsel = value

    def _result_reader(self, channel: int) -> Callable[[int], int]:
        return lambda _now: self.results[channel]

    def reset(self) -> None:
        """Idle, results 0, noise generator reseeded."""
        super().reset()
        if self._pending is not None:
            self._pending.cancel()
        self._pending = None
        self._rng = np.random.default_rng(self._seed)
        if self.native is not None:
            self.native.start_pending = self.native.cr_dirty = self.native.dr = 0
            self.native.log_len = 0
            self.native.results[:] = [0] * 8
            if self._ending_in_c():
                self._fast_state.due_cycle, self._fast_state.due_adc = NO_DUE, None
        self.sr = 0
        self._registers.chsel = 0
        self.results = [0] * len(self.sources)
        self._samples.clear()
        self._sequence = []
        self._held = None

    @property
    def _cr(self) -> int:
        return self.bank.values[0x00]

    def _write_cr(self, value: int, now_cycles: int) -> None:
        self.bank.values[0x00] = value & ~CR_START  # START is a trigger and reads 0
        if value & CR_START and value & CR_EN and not self.sr & SR_BUSY:
            self._start_sequence(now_cycles)

    def _write_sr(self, value: int, _now: int) -> None:
        self.sr &= ~(value & (SR_EOC | SR_OVR | SR_EOS))

    def _read_dr(self, _now: int) -> int:
        self.sr &= ~SR_EOC
        return self.bank.values[0x10]

    def _channels(self) -> list[int]:
        if self._cr & CR_SCAN:
            mask = self.bank.values[0x0C]
            return [n for n in range(len(self.sources)) if mask & (1 << n)]
        return [self.bank.values[0x08] % max(1, len(self.sources))]

    def _start_sequence(self, now_cycles: int) -> None:
        self._sequence = self._channels()
        if self._sequence:
            self.sr |= SR_BUSY
            self._sample(now_cycles)

    def _sample(self, now_cycles: int) -> None:
        channel = self._sequence.pop(0)
        volts = self.sources[channel].sample_V(now_cycles)
        self._held = (now_cycles, channel, volts)
        self._pending = self._scheduler.schedule(now_cycles + self.conversion_cycles,
                                                 self._complete, name=self._eoc_name)

    def quantize(self, volts: float) -> int:
        """The 12-bit code for an input voltage (with offset and noise), clamped."""
        if self.noise_V_rms:
            volts += float(self._rng.normal(0.0, self.noise_V_rms))
        code = round((volts + self.offset_V) / self.reference_V * FULL_SCALE)
        return min(FULL_SCALE, max(0, code))

    def _complete(self, cycle: int) -> None:
        assert self._held is not None
        sampled_at, channel, volts = self._held
        code = self.quantize(volts)
        self.samples.append(AdcSample(sampled_at, channel, volts, code))  # (after C's)
        if self.sr & SR_EOC:
            self.sr |= SR_OVR
        self.results[channel] = code
        self.bank.values[0x10] = code
        if self.native is not None:
            self.native.dr = self.native.results[channel] = code
        self.sr |= SR_EOC
        interrupt = bool(self._cr & CR_EOCIE)
        if self._sequence:
            self._sample(cycle)
        else:
            self.sr |= SR_EOS
            interrupt |= bool(self._cr & CR_EOSIE)
            if self._cr & CR_CONT and self._cr & CR_EN:
                self._start_sequence(cycle)
            else:
                self.sr &= ~SR_BUSY
                self._pending = None
        if interrupt and self._irq is not None:
            self._irq.pend()
