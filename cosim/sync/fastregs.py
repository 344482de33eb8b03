"""Basic timers' CNT reads and SR clears, and UARTs' SR and CR reads, served in C
(``_fastregs.c``), on the CPU of the native GPIO path (:mod:`cosim.sync.fastgpio`), which
times the CNT reads.

An Arduino sketch reads TIM1's CNT (the core-cycle counter) at every delay() and clears
its compare flag at every alarm: thousands of accesses a run, each a Python callback
before. A CNT read is timed to the exact cycle of the loading instruction by the GPIO
path's C locator and computed from the timer's anchor, which
:class:`~cosim.iss.peripherals.timer.BasicTimer` mirrors into the record at every change;
an SR clear waits in the record until Python folds it in, as :mod:`cosim.sync.fastio`'s
do (so the native wake serves these timers' overflows too). Serial output reads the
UART's SR and CR in every interrupt: the :class:`~cosim.iss.peripherals.uart.Uart` keeps
them in the record as it changes them. ``COSIM_FASTREGS=0`` leaves every access to
Python, the reference.

A timer's CCR1 word write (every delay()'s alarm) is served in C too, with
``BasicTimer._schedule_match``'s arithmetic at the write's exact cycle: the match it plans,
with its sequence number drawn from the scheduler's counter as ``schedule`` would draw it,
waits in the record, and the scheduler has the timer adopt it (a Python event drawn
earlier) before it answers any question; a nearer match lowers the running deadline, as
``MmioAccesses`` does after a Python write. ``COSIM_NATIVE_ALARM=0`` leaves those writes
to Python.

The match itself can be fired by the native wake (:mod:`cosim.iss.native_wake`, one of its
sources): a :class:`LentEvent` lends it, with SR, for a call, and C sets CC1IF and pends
the interrupt as ``BasicTimer._on_match`` does (``COSIM_WAKE_ALARM=0``: Python fires it).
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cosim.iss.peripherals.timer import BasicTimer
from cosim.iss.peripherals.uart import Uart
from cosim.iss.raw_callbacks import NativeMmio, native_mmio
from cosim.iss.unicorn_calls import check_layouts, native_helper
from cosim.switches import switch_on

ENV_VAR = "COSIM_FASTREGS"
ALARM_ENV_VAR = "COSIM_NATIVE_ALARM"  # "0": CCR1 writes in Python
WAKE_ALARM_ENV_VAR = "COSIM_WAKE_ALARM"  # "0": the native wake leaves the match to Python
MATCH_LOG = 4096  # matches the wake fires before it returns for Python to fold them
SLOTS_PER_PAGE = 4
UART_LOG = 32  # as _fastregs.c's FR_UART_LOG
UART_TX_LOG = 256  # as _fastregs.c's FR_UART_TX_LOG
WAKE_UART_ENV_VAR = "COSIM_WAKE_UART"  # "0": the native wake leaves frame ends to Python
PAGE_BYTES = 4096
_u32, _u64, _ptr = ctypes.c_uint32, ctypes.c_uint64, ctypes.c_void_p


class TimerMirror(ctypes.Structure):
    """``fr_timer`` of _fastregs.c: the SR clears waiting for Python, and the counter's
    anchor as BasicTimer keeps it (``count_ok`` 0: stale, CNT reads go to Python)."""

    _fields_ = (
        ("pending_clear", _u32), ("count_ok", _u32), ("enabled", _u32), ("psc", _u32),
        ("arr", _u32), ("anchor_count", _u32), ("anchor_cycle", _u64),
        ("alarm_ok", _u32), ("cc1ie", _u32), ("overflow_cycle", _u64),
        ("ccr1", _u32), ("match_new", _u32), ("match_live", _u32), ("reserved", _u32),
        ("match_cycle", _u64), ("match_sequence", _u64),
        ("sequence_counter", _ptr), ("deadline", _ptr), ("adopt_flag", _ptr),
        ("wake_held", _u32), ("sr", _u32), ("wake_irq", ctypes.c_int32), ("reserved2", _u32),
        ("wake_cycle", _u64), ("draws", _u64), ("match_log", ctypes.POINTER(_u64)),
        ("match_log_len", _u64), ("match_log_cap", _u64),
    )


class UartMirror(ctypes.Structure):
    """``fr_uart`` of _fastregs.c: a UART's SR and CR as Python keeps them, the shifter's
    and the holding register's state, and the DR writes C served, for Python to log."""

    _fields_ = (("sr", _u32), ("cr", _u32), ("shifter_busy", _u32), ("holding_full", _u32),
                ("holding", _u32), ("log_len", _u32), ("log_cycles", _u64 * UART_LOG),
                ("log_bytes", _u32 * UART_LOG),
                ("wake_held", _u32), ("shifter", _u32), ("wake_irq", ctypes.c_int32),
                ("reserved", _u32), ("tx_cycle", _u64), ("tx_sequence", _u64),
                ("frame_cycles", _u64), ("draws", _u64), ("tx_log_len", _u64),
                ("tx_log_cycles", _u64 * UART_TX_LOG), ("tx_log_bytes", _u32 * UART_TX_LOG))


class RegisterRegion(ctypes.Structure):
    """``fr_region`` of _fastregs.c: one MMIO page Unicorn calls C for."""

    _fields_ = (
        ("cpu", _ptr), ("locate", _ptr), ("replay_flag", _ptr), ("page", _u64),
        ("py_read", _ptr), ("py_write", _ptr), ("timers", _ptr * SLOTS_PER_PAGE),
        ("uarts", _ptr * SLOTS_PER_PAGE), ("native_accesses", _u64), ("python_accesses", _u64),
    )


def fastregs_enabled() -> bool:
    """``COSIM_FASTREGS``: on unless "0", "off", "no" or "false"."""
    return switch_on(ENV_VAR)


def alarm_enabled() -> bool:
    """``COSIM_NATIVE_ALARM``: on unless "0", "off", "no" or "false"."""
    return switch_on(ALARM_ENV_VAR)


class LentEvent:
    """A device's event that ``_fastregs.c`` keeps and fires, lent to the native wake (its
    ``sources``): a timer's compare match (``fr_alarm_fire``), a UART's frame end
    (``fr_uart_tx_fire``; Python hands the frames to the sinks after)."""

    def __init__(self, name: str, record: ctypes.Structure, fire: int,
                 fields: tuple[str, str, str, str], current: Callable[[], Any],
                 lend: Callable[[], int | None], take_back: Callable[[], None]) -> None:
        self.name = name
        self._record, self._fire, self._fields = record, fire, fields
        self._current, self._lend, self._take_back = current, lend, take_back

    def serves(self, event: Any) -> bool:
        """Whether ``event`` is the device's, which the wake can fire."""
        return self._current() is event

    def hand_over(self, source: Any) -> bool:
        """Lend the event to the wake, in ``source`` (a WakeSourceRecord); False when the
        device cannot now."""
        irq = self._lend()
        if irq is None:
            return False
        source.lend(self._record, self._fire, self._fields, irq)
        return True

    def take_back(self) -> None:
        """Fold in what the wake did, and take the event back."""
        self._take_back()


def fastregs_library() -> ctypes.CDLL | None:
    """The built _fastregs library (its layouts checked), or None: not built."""
    library = native_helper(Path(__file__).resolve().parent, "_fastregs")
    if library is None:
        return None
    check_layouts(library, "_fastregs.c", {"fr_sizeof_timer": TimerMirror,
                                           "fr_sizeof_uart": UartMirror,
                                           "fr_sizeof_region": RegisterRegion})
    return library


class FastRegisters:
    """The timers and UARTs served natively on one CPU: ``cpu_record`` and ``locate`` are the
    address of the locator's CPU record and of its C function
    (``int64_t locate(record, address, is_write, value)``: the access's cycle or -1),
    ``replay_flag`` the address of the flag a pending replay sets; ``cpu``, when given,
    the CPU whose timers' CCR1 writes C may serve (its scheduler adopts the matches)."""

    def __init__(self, library: ctypes.CDLL, cpu_record: int, locate: int,
                 replay_flag: int, cpu: Any = None) -> None:
        self._lib = library
        self._cpu_record, self._locate, self._replay_flag = cpu_record, locate, replay_flag
        self._regions: dict[int, RegisterRegion] = {}
        self._kept: list[Any] = []
        self.timers: list[BasicTimer] = []
        self.uarts: list[Uart] = []
        self._alarms: list[BasicTimer] = []
        self._adopt_flag: ctypes.c_uint32 | None = None
        self._cpu: Any = cpu
        self._alarm = cpu is not None and alarm_enabled()

    def _serve_alarm(self, timer: BasicTimer, record: TimerMirror) -> None:
        cpu = self._cpu
        scheduler = cpu.scheduler
        if self._adopt_flag is None:
            if scheduler.adopt_flag is not None:
                return  # another native path's events there: its CCR1 stays in Python
            self._adopt_flag = scheduler.adopt_flag = ctypes.c_uint32(0)
            scheduler.adopt = self._adopt
        clock_state = cpu.clock.state
        record.sequence_counter = ctypes.addressof(scheduler.sequence_counter)
        record.deadline = ctypes.addressof(clock_state) + \
            type(clock_state).deadline_cycles.offset
        record.adopt_flag = ctypes.addressof(self._adopt_flag)
        self._kept += [clock_state, scheduler.sequence_counter]
        timer.serve_alarm(record)
        self._alarms.append(timer)
        wake, line = getattr(cpu, "wake", None), timer.irq_line
        if wake is not None and switch_on(WAKE_ALARM_ENV_VAR) and \
                (line is None or line.pend_exception == cpu.scs.state.pend):
            log = (_u64 * MATCH_LOG)()
            record.match_log = ctypes.cast(log, ctypes.POINTER(_u64))
            record.match_log_cap = MATCH_LOG
            self._kept.append(log)
            fire = ctypes.cast(self._lib.fr_alarm_fire, ctypes.c_void_p).value or 0
            wake.sources.append(LentEvent(
                f"{timer.name} compare match", record, fire,
                ("wake_cycle", "match_sequence", "draws", "wake_held"),
                lambda: timer.match_event, timer.lend_alarm, timer.take_alarm_back))

    def _adopt(self) -> None:
        flag = self._adopt_flag
        assert flag is not None
        flag.value = 0
        for timer in self._alarms:
            timer.adopt_native_match()

    def serve(self, device: Any) -> bool:
        """Serve ``device``'s CNT reads and SR clears, when it is a basic timer no other
        native path serves, or its SR and CR reads, when it is a UART."""
        if isinstance(device, BasicTimer) and device.native is None:
            timer = TimerMirror()
            self._region_of(device).timers[device.base % PAGE_BYTES // 0x400] = \
                ctypes.addressof(timer)
            self._kept.append(timer)
            device.native = device.counter_mirror = timer
            device.mirror_count()
            self.timers.append(device)
            if self._alarm:
                self._serve_alarm(device, timer)
            return True
        if isinstance(device, Uart) and device.mirror is None:
            uart = UartMirror()
            self._region_of(device).uarts[device.base % PAGE_BYTES // 0x400] = \
                ctypes.addressof(uart)
            self._kept.append(uart)
            device.mirror_registers(uart)
            self.uarts.append(device)
            cpu = self._cpu
            wake, line = getattr(cpu, "wake", None), device.irq_line
            if wake is not None and switch_on(WAKE_UART_ENV_VAR) and \
                    (line is None or line.pend_exception == cpu.scs.state.pend):
                fire = ctypes.cast(self._lib.fr_uart_tx_fire, ctypes.c_void_p).value or 0
                wake.sources.append(LentEvent(
                    f"{device.name} frame end", uart, fire,
                    ("tx_cycle", "tx_sequence", "draws", "wake_held"),
                    lambda: device.tx_event, device.lend_tx, device.take_tx_back))
            return True
        return False

    def _region_of(self, device: Any) -> RegisterRegion:
        page = device.base & ~(PAGE_BYTES - 1)
        region = self._regions.get(page)
        if region is None:
            region = self._regions[page] = RegisterRegion(
                cpu=self._cpu_record, locate=self._locate, replay_flag=self._replay_flag,
                page=page)
        return region

    def native_pages(self, page: int) -> NativeMmio | None:
        """The C callbacks and region record of ``page``, when a served device is there."""
        region = self._regions.get(page)
        if region is None:
            return None
        return native_mmio(self._lib.fr_mmio_read, self._lib.fr_mmio_write, region)

    def counts(self) -> tuple[int, int]:
        """(accesses served natively, accesses passed to Python) on the served pages."""
        return (sum(int(region.native_accesses) for region in self._regions.values()),
                sum(int(region.python_accesses) for region in self._regions.values()))
