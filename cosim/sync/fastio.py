"""The native fast path of the hot peripheral accesses: DAC data writes and ADC
conversion starts against a plant held natively (:mod:`cosim.sync.native_plant`).

Unicorn calls ``_fastio.c`` directly for the pages of the DAC and ADC it serves. A DR
write or a single-mode CR start is timed to the exact cycle of the accessing instruction
from the registers, with the same rules as :mod:`cosim.iss.access_locator` (each block's
candidate loads and stores are handed to C once, as a "plan"), advances the plant in C
and returns without entering Python. Everything else goes to the Python callbacks as
before: other registers, an access the registers cannot time (which then stops and
replays), a replay, a DAC with faults, a plant someone traces at every synchronisation
(``on_commit`` listeners), an ADC channel that is not a native plant output.

What the native path did waits in its records until Python looks: the scheduler folds a
conversion start in (scheduling its end) before it fires or reports an event, and each
device folds its own before any Python access. Times are integer cycles throughout.
"""

from __future__ import annotations

import ctypes
import functools
from typing import Any

from unicorn.unicorn_py3.unicorn import uclib

from cosim.iss.cpu import Cpu
from cosim.iss.peripherals.adc import Adc
from cosim.iss.peripherals.dac import Dac
from cosim.iss.peripherals.timer import SR, BasicTimer
from cosim.iss.raw_callbacks import NativeMmio, native_mmio
from cosim.iss.system.registers import Access
from cosim.iss.timing.clock import ClockState
from cosim.iss.unicorn_calls import address_of, check_layouts, engine_handle
from cosim.sync.access_plans import store_plan
from cosim.sync.native_plant import _PLAN, NativeLinearRunner, fastio_mode
from cosim.sync.ports import PlantInputPort, PlantOutputPort

WORDS_PER_PAGE = 1024
MAX_DEVICES = 8
KIND_DAC_DR, KIND_ADC_CR, KIND_W1C = 1, 2, 3  # what serves a write
KIND_ADC_DR, KIND_ADC_SR = 1, 2  # what serves a read


class FastIoDac(ctypes.Structure):
    """``fio_dac`` of _fastio.c."""

    _fields_ = (
        ("enabled", ctypes.c_uint32), ("code", ctypes.c_uint32),
        ("native_ok", ctypes.c_uint32), ("input", ctypes.c_int32),
        ("reference_V", ctypes.c_double), ("accepted", ctypes.c_uint64),
        ("log_cycles", ctypes.POINTER(ctypes.c_uint64)),
        ("log_volts", ctypes.POINTER(ctypes.c_double)),
        ("log_len", ctypes.c_uint64), ("log_cap", ctypes.c_uint64),
    )


class FastIoAdc(ctypes.Structure):
    """``fio_adc`` of _fastio.c."""

    _fields_ = (
        ("cr", ctypes.c_uint32), ("cr_dirty", ctypes.c_uint32), ("sr", ctypes.c_uint32),
        ("chsel", ctypes.c_uint32), ("channels", ctypes.c_uint32),
        ("native_ok", ctypes.c_uint32), ("start_pending", ctypes.c_uint32),
        ("start_channel", ctypes.c_uint32),
        ("conversion_cycles", ctypes.c_uint64), ("start_cycle", ctypes.c_uint64),
        ("start_volts", ctypes.c_double),
        ("sources", ctypes.c_int32 * 8),
        ("dr", ctypes.c_uint32), ("quiet_ok", ctypes.c_uint32),
        ("reference_V", ctypes.c_double), ("offset_V", ctypes.c_double),
        ("results", ctypes.c_uint32 * 8),
        ("log_cycles", ctypes.POINTER(ctypes.c_uint64)),
        ("log_channels", ctypes.POINTER(ctypes.c_uint32)),
        ("log_codes", ctypes.POINTER(ctypes.c_uint32)),
        ("log_volts", ctypes.POINTER(ctypes.c_double)),
        ("log_len", ctypes.c_uint64), ("log_cap", ctypes.c_uint64),
    )


class FastIoW1c(ctypes.Structure):
    """``fio_w1c`` of _fastio.c: the clears of a status register, waiting for Python."""

    _fields_ = (("pending_clear", ctypes.c_uint32), ("reserved", ctypes.c_uint32))


class FastIoRegion(ctypes.Structure):
    """``fio_region`` of _fastio.c: one MMIO page Unicorn calls C for."""

    _fields_ = (
        ("state", ctypes.c_void_p), ("page", ctypes.c_uint64),
        ("py_read", ctypes.c_void_p), ("py_write", ctypes.c_void_p),
        ("kind", ctypes.c_uint8 * WORDS_PER_PAGE),
        ("read_kind", ctypes.c_uint8 * WORDS_PER_PAGE),
        ("slot", ctypes.c_uint8 * WORDS_PER_PAGE),
        ("devices", ctypes.c_void_p * MAX_DEVICES),
    )


def _check_layouts(library: ctypes.CDLL) -> None:
    check_layouts(library, "_fastio.c", {"fio_sizeof_dac": FastIoDac,
                                         "fio_sizeof_adc": FastIoAdc,
                                         "fio_sizeof_region": FastIoRegion,
                                         "fio_sizeof_w1c": FastIoW1c})


class FastIo:
    """The native peripheral path of one Simulation: its CPU, its native plant runner and
    the devices it serves (``serve`` them before the CPU attaches them)."""

    def __init__(self, library: ctypes.CDLL, cpu: Cpu, runner: NativeLinearRunner) -> None:
        _check_layouts(library)
        self._lib = library
        self._cpu = cpu
        self._runner = runner
        state = self.state = runner.native
        clock_state = cpu.clock.state
        base = ctypes.addressof(clock_state)
        state.uc = engine_handle(cpu.uc).value
        state.reg_read = address_of(uclib.uc_reg_read)
        state.clock_cycles = base + ClockState.cycles.offset
        state.deadline_cycles = base + ClockState.deadline_cycles.offset
        state.block_address = base + ClockState.block_address.offset
        state.block_size = base + ClockState.block_size.offset
        self._plan_callback = _PLAN(self._plan)
        state.plan = ctypes.cast(self._plan_callback, ctypes.c_void_p).value
        self._kept: list[Any] = [clock_state]  # what C points into stays alive
        self._regions: dict[int, FastIoRegion] = {}
        self.adcs: list[Adc] = []
        self.dacs: list[Dac] = []
        cpu.mmio.add_replay_record(state)
        cpu.mmio.on_code_change(self.forget_code)
        # A plan holds the cycle of each access inside its block: it goes with the cost.
        cpu.clock.costs.on_change(self.forget_code)
        scheduler = cpu.scheduler
        state.sequence_counter = ctypes.addressof(scheduler.sequence_counter)
        self._kept.append(scheduler.sequence_counter)
        scheduler.native_pending = state
        scheduler.prepare = self.flush
        complete = library.fio_complete_due
        pointer = ctypes.addressof(state)
        # A partial, not a lambda: one Python frame fewer on every step that ends a
        # conversion in C.
        scheduler.complete_native = functools.partial(complete, pointer)
        scheduler.native_complete = (ctypes.cast(complete, ctypes.c_void_p).value or 0, pointer)

    def __del__(self) -> None:
        # The devices may outlive this: fold their logs in first; the frees leave empty
        # logs behind (length and capacity 0), never a dangling one.
        for dac in self.dacs:
            dac.flush_native()
            self._lib.fio_dac_free(ctypes.addressof(dac.native))
        for adc in self.adcs:
            adc.flush_native()
            self._lib.fio_adc_free(ctypes.addressof(adc.native))

    # --- set-up -------------------------------------------------------------------

    def _region(self, page: int) -> FastIoRegion:
        region = self._regions.get(page)
        if region is None:
            region = FastIoRegion()
            region.state = ctypes.addressof(self.state)
            region.page = page
            self._regions[page] = region
        return region

    def _claim(self, device: Any, record: ctypes.Structure, offset: int, kind: int,
               read_kind: int = 0) -> None:
        address = device.base + offset
        page = address & ~(WORDS_PER_PAGE * 4 - 1)
        region = self._region(page)
        slot = next((k for k in range(MAX_DEVICES) if region.devices[k] in
                     (None, ctypes.addressof(record))), None)
        if slot is None:
            return
        region.devices[slot] = ctypes.addressof(record)
        word = (address - page) >> 2
        region.kind[word] = kind
        region.read_kind[word] = read_kind
        region.slot[word] = slot
        self._kept.append(record)

    def serve(self, device: Any) -> None:
        """Serve ``device``'s hot registers natively when it is a fault-free DAC driving
        the native plant (DR writes), an ADC (CR starts of channels reading the native
        plant, SR and DR reads) or a timer (SR clears)."""
        if isinstance(device, Dac) and not device.has_faults:
            sink = device.sink
            if isinstance(sink, PlantInputPort) and sink.runner is self._runner:
                dac = FastIoDac(native_ok=1, input=sink.index,
                                reference_V=device.reference_V)
                dac.enabled = device.bank.values[0x00] & 1
                device.native = dac
                self.dacs.append(device)
                self._claim(device, dac, 0x04, KIND_DAC_DR)
        elif isinstance(device, Adc) and 0 < len(device.sources) <= 8 and \
                device.bank.registers[0x10].access is Access.RO:
            adc = FastIoAdc(native_ok=1, channels=len(device.sources),
                            conversion_cycles=device.conversion_cycles,
                            quiet_ok=int(not device.noise_V_rms),
                            reference_V=device.reference_V, offset_V=device.offset_V)
            for channel, source in enumerate(device.sources):
                native = isinstance(source, PlantOutputPort) and source.runner is self._runner
                adc.sources[channel] = source.index if isinstance(source, PlantOutputPort) \
                    and native else -1
            device.serve_natively(adc, self.state)
            self.adcs.append(device)
            self._claim(device, adc, 0x00, KIND_ADC_CR)
            self._claim(device, adc, 0x04, 0, KIND_ADC_SR)
            self._claim(device, adc, 0x10, 0, KIND_ADC_DR)
        elif isinstance(device, BasicTimer):
            status = FastIoW1c()
            device.native = status
            self._claim(device, status, SR, KIND_W1C)

    def native_pages(self, page: int) -> NativeMmio | None:
        """The C callbacks and region record of ``page``, when a served device lives
        there (for Cpu.attach)."""
        region = self._regions.get(page)
        if region is None:
            return None
        return native_mmio(self._lib.fio_mmio_read, self._lib.fio_mmio_write, region)

    # --- the native path's Python side ------------------------------------------------

    def flush(self) -> None:
        """Fold every native conversion start in (the scheduler calls this first)."""
        self.state.pending = 0
        for adc in self.adcs:
            adc.flush_native()

    def forget_code(self) -> None:
        """The code in memory changed: drop every plan."""
        self._lib.fio_forget_plans(ctypes.addressof(self.state))

    def _plan(self, block_address: int, block_size: int, is_write: int) -> int:
        # Called from C for a block it has no plan of: its candidates for that direction.
        return store_plan(self._lib.fio_set_plan, ctypes.addressof(self.state), self._cpu,
                          block_address, block_size, is_write)

    def plan_count(self) -> int:
        """How many blocks have an access plan in C (each direction counts once)."""
        return int(self._lib.fio_plan_count(ctypes.addressof(self.state)))

    def counts(self) -> tuple[int, int]:
        """(accesses served natively, accesses passed to Python) on the served pages."""
        return int(self.state.native_accesses), int(self.state.python_accesses)


def fast_io_for(cpu: Cpu, runner: Any) -> FastIo | None:
    """The native peripheral path for ``cpu`` against ``runner``, or None: it needs a
    native plant runner, the native cycle clock and ``COSIM_FASTIO`` at its default."""
    if not isinstance(runner, NativeLinearRunner) or fastio_mode() != "all":
        return None
    if cpu.clock.kind != "native":
        return None
    return FastIo(runner._lib, cpu, runner)
