"""The native path of GPIO output writes: BSRR and ODR stores that drive the stepper held
by :mod:`cosim.sync.native_stepper`, served in ``_fastgpio.c`` without entering Python.

Unicorn calls C for the GPIO page. A BSRR or ODR store is timed to the exact cycle of the
accessing instruction from the registers, with the rules of
:mod:`cosim.iss.access_locator` (each block's candidate stores handed to C once, as a
plan), and each changed output pin drives its plant input through the native runner at
that cycle. The new ODR, the pin changes the trace observes and the plant's commits wait
in C until Python looks (:meth:`GpioPort.flush_native`, the runner's ``flush_native``,
the trace's ``settle``). Everything else goes to the Python callbacks: reads, other
registers, a store the registers cannot time (which stops and replays), a replay, a pin
whose sink only Python can drive, an observer or commit listener that must see each
change as it happens, a runner that Python holds.
"""

from __future__ import annotations

import ctypes
import functools
from typing import Any

from unicorn.unicorn_py3.unicorn import uclib

from cosim.iss.cpu import Cpu
from cosim.iss.peripherals.gpio import PINS, GpioPort
from cosim.iss.peripherals.ports import UNCONNECTED
from cosim.iss.raw_callbacks import NativeMmio, native_mmio
from cosim.iss.timing.clock import ClockState
from cosim.iss.unicorn_calls import address_of, check_layouts, engine_handle
from cosim.sync.access_plans import store_plan
from cosim.sync.fastregs import FastRegisters, fastregs_enabled, fastregs_library
from cosim.sync.native_stepper import NativeStepperRunner, fastgpio_library, fastgpio_mode
from cosim.sync.ports import PlantInputPort

PORTS_PER_PAGE = 4
PAGE_BYTES = 4096
SINK_NONE, SINK_PYTHON = -2, -1
_PLAN = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_uint32, ctypes.c_uint32, ctypes.c_uint32)
# int64_t fg_cycle_of_access(fg_cpu *, uint32_t address, uint32_t is_write, uint32_t value)
_LOCATE = ctypes.CFUNCTYPE(ctypes.c_int64, ctypes.c_void_p, ctypes.c_uint32, ctypes.c_uint32,
                           ctypes.c_uint32)
_u32, _ptr = ctypes.c_uint32, ctypes.c_void_p


class GpioCpu(ctypes.Structure):
    """``fg_cpu`` of _fastgpio.c."""

    _fields_ = (
        ("uc", _ptr), ("reg_read", _ptr), ("clock_cycles", _ptr), ("block_address", _ptr),
        ("block_size", _ptr), ("plan", _ptr), ("replay_pending", _u32), ("reserved", _u32),
        ("replay_flag", _ptr),
        ("native_accesses", ctypes.c_uint64), ("python_accesses", ctypes.c_uint64),
        ("plans", _ptr),
    )


class GpioNative(ctypes.Structure):
    """``fg_port`` of _fastgpio.c: the port's output state while C serves it."""

    _fields_ = (
        ("plant", _ptr), ("moder", _u32), ("odr", _u32), ("driven_odr", _u32), ("ok", _u32),
        ("observed", _u32), ("dirty", _u32), ("bsrr", _u32), ("bsrr_written", _u32),
        ("sink", ctypes.c_int32 * PINS),
        ("high", ctypes.c_double * PINS), ("low", ctypes.c_double * PINS),
        ("log_cycles", ctypes.POINTER(ctypes.c_uint64)),
        ("log_changes", ctypes.POINTER(ctypes.c_uint32)),
        ("log_len", ctypes.c_uint64), ("log_cap", ctypes.c_uint64),
    )


class GpioRegion(ctypes.Structure):
    """``fg_region`` of _fastgpio.c: one MMIO page Unicorn calls C for."""

    _fields_ = (("cpu", _ptr), ("page", ctypes.c_uint64), ("py_read", _ptr), ("py_write", _ptr),
                ("ports", _ptr * PORTS_PER_PAGE))


def _check_layouts(library: ctypes.CDLL) -> None:
    check_layouts(library, "_fastgpio.c", {"fg_sizeof_cpu": GpioCpu,
                                           "fg_sizeof_port": GpioNative,
                                           "fg_sizeof_region": GpioRegion})


class FastGpio:
    """The native GPIO write path of one Simulation: its CPU, the native stepper runner
    and the ports it serves (``serve`` them before the CPU attaches them). It also
    locates the CPU's other timed accesses in C (``native_locator``; False in tests
    leaves them to the Python locator, the reference)."""

    native_locator = True

    def __init__(self, library: ctypes.CDLL, cpu: Cpu, runner: NativeStepperRunner) -> None:
        _check_layouts(library)
        self._lib = library
        self._cpu = cpu
        self._runner = runner
        state = self.state = GpioCpu()
        clock_state = cpu.clock.state
        base = ctypes.addressof(clock_state)
        state.uc = engine_handle(cpu.uc).value
        state.reg_read = address_of(uclib.uc_reg_read)
        state.clock_cycles = base + ClockState.cycles.offset
        state.block_address = base + ClockState.block_address.offset
        state.block_size = base + ClockState.block_size.offset
        self._plan_callback = _PLAN(self._plan)
        state.plan = ctypes.cast(self._plan_callback, ctypes.c_void_p).value
        if library.fg_cpu_init(ctypes.addressof(state)) != 0:
            raise MemoryError("the native GPIO path's plans could not be allocated")
        self._kept: list[Any] = [clock_state]
        self._regions: dict[int, GpioRegion] = {}
        self.ports: list[GpioPort] = []
        # A replayed store is Python's: C reads the flag MmioAccesses.begin_replay sets.
        cpu.mmio.add_replay_record(state)
        state.replay_flag = ctypes.addressof(state) + GpioCpu.replay_pending.offset
        cpu.mmio.on_code_change(functools.partial(library.fg_forget_plans,
                                                  ctypes.addressof(state)))
        # Every other timed access of this CPU is located by the same C code too, and
        # the basic timers' CNT reads and SR clears and the UARTs' SR and CR reads are
        # served in C with it (cosim.sync.fastregs).
        self.registers: FastRegisters | None = None
        if self.native_locator:
            locate = _LOCATE(address_of(library.fg_cycle_of_access))
            cpu.mmio.native_locate = functools.partial(locate, ctypes.addressof(state))
            registers_library = fastregs_library() if fastregs_enabled() else None
            if registers_library is not None:
                self.registers = FastRegisters(registers_library, ctypes.addressof(state),
                                               address_of(library.fg_cycle_of_access),
                                               state.replay_flag, cpu)

    def __del__(self) -> None:
        for port in self.ports:
            port.flush_native()
            self._lib.fg_port_free(ctypes.addressof(port.native))
        self._lib.fg_cpu_free(ctypes.addressof(self.state))

    def flush(self) -> None:
        """Fold in everything the native paths logged: the commits, the pin changes, the
        timers' SR clears and CCR1 writes."""
        self._runner.flush_native()
        for port in self.ports:
            port.flush_native()
        if self.registers is not None:
            for timer in self.registers.timers:
                timer.flush_native()

    def serve(self, device: Any) -> None:
        """Serve ``device``'s output writes natively when it is a GPIO port (a basic
        timer's or a UART's register accesses, :mod:`cosim.sync.fastregs`, unless
        ``COSIM_FASTREGS`` is off)."""
        if not isinstance(device, GpioPort):
            if self.registers is not None:
                self.registers.serve(device)
            return
        record = GpioNative()
        record.plant = self._runner._pointer
        for pin, sink in enumerate(device.sinks):
            if isinstance(sink, PlantInputPort) and sink.runner is self._runner:
                record.sink[pin] = sink.index
                record.high[pin], record.low[pin] = sink.high_value, sink.low_value
            else:
                record.sink[pin] = SINK_NONE if sink is UNCONNECTED else SINK_PYTHON
        page = device.base & ~(PAGE_BYTES - 1)
        region = self._regions.get(page)
        if region is None:
            region = self._regions[page] = GpioRegion(cpu=ctypes.addressof(self.state),
                                                      page=page)
        region.ports[(device.base - page) // 0x400] = ctypes.addressof(record)
        self._kept.append(record)
        self.ports.append(device)
        self._runner.ports.append(device)
        device.serve_natively(record, self._runner)

    def native_pages(self, page: int) -> NativeMmio | None:
        """The C callbacks and region record of ``page``, when a served port is there."""
        region = self._regions.get(page)
        if region is None:
            return self.registers.native_pages(page) if self.registers is not None else None
        return native_mmio(self._lib.fg_mmio_read, self._lib.fg_mmio_write, region)

    def _plan(self, block_address: int, block_size: int, is_write: int) -> int:
        # Called from C for a block it has no plan of: its candidate stores.
        return store_plan(self._lib.fg_set_plan, ctypes.addressof(self.state), self._cpu,
                          block_address, block_size, is_write)

    def counts(self) -> tuple[int, int]:
        """(stores served natively, accesses passed to Python) on the served pages."""
        return int(self.state.native_accesses), int(self.state.python_accesses)


def fast_gpio_for(cpu: Cpu, runner: Any) -> FastGpio | None:
    """The native GPIO write path for ``cpu`` against ``runner``, or None: it needs a
    native stepper runner, the native cycle clock and ``COSIM_FASTGPIO`` at its default."""
    if not isinstance(runner, NativeStepperRunner) or fastgpio_mode() != "all":
        return None
    if cpu.clock.kind != "native":
        return None
    library = fastgpio_library()
    if library is None:
        return None
    return FastGpio(library, cpu, runner)
