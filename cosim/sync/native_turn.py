"""A servo mark's whole turn in C (``_zohturn.c``): the mark, the plant's sync and
sample, the interrupt, the handler's DAC write driving the plant.

With the plant held by :class:`~cosim.sync.native_zoh.NativeZohRunner`, the disk drive's
turn needs Python for none of its steps:

- the servo demodulator's mark (:meth:`ServoDemodulator._on_mark
  <cosim.iss.peripherals.servo_demod.ServoDemodulator._on_mark>`: the plant synced to the
  mark and sampled, TRACK, PES and STAMP latched, SR, the interrupt) is fired by the native
  wake (``cosim/iss/_wake.c``) while the core sleeps, through ``zt_fire_mark``; the wake
  then takes the interrupt and runs the handler to its next WFI;
- the handler's DAC DR store, timed in C (``_timedwrite.c``), is applied by ``zt_dac_store``
  (the code, the accepted count, the log, the plant's input at the store's cycle);
- the plant's commits, the DAC's writes and the servo's samples wait in logs that Python
  folds in when it looks (the trace's settler, ``Dac.flush_native``, the wake's take-back).

Anything C cannot do exactly as Python (a crossing of the plant's saturation, which
Python locates; a disabled DAC; a full log) is handed to Python untouched, which then does
all of it. ``COSIM_NATIVE_TURN=plant`` keeps the mark and the DAC write in Python (the
native runner alone); ``0`` neither. Cycles, traces, samples and metrics are the same
either way (tests/testbenches/test_disk_turn.py).
"""

from __future__ import annotations

import ctypes
from typing import Any

from cosim.iss.peripherals.dac import Dac
from cosim.iss.peripherals.servo_demod import ServoDemodulator, WakeMarks
from cosim.iss.unicorn_calls import check_layouts
from cosim.sync.native_zoh import NativeZohRunner, turn_library, turn_mode
from cosim.sync.ports import PlantInputPort, PlantOutputPort

LOG_ITEMS = 4096  # DAC writes or marks logged before C hands the next to Python

_u32, _i32, _u64, _i64, _f64, _ptr = (ctypes.c_uint32, ctypes.c_int32, ctypes.c_uint64,
                                      ctypes.c_int64, ctypes.c_double, ctypes.c_void_p)


class TurnDac(ctypes.Structure):
    """``zt_dac`` of _zohturn.c; its first fields are the ones ``Dac.flush_native`` folds."""

    _fields_ = (
        ("enabled", _u32), ("code", _u32), ("ok", _u32), ("input", _u32),
        ("reference_V", _f64), ("accepted", _u64),
        ("log_cycles", ctypes.POINTER(_u64)), ("log_volts", ctypes.POINTER(_f64)),
        ("log_len", _u64), ("log_cap", _u64), ("plant", _ptr), ("native_writes", _u64),
    )


class TurnServo(ctypes.Structure):
    """``zt_servo`` of _zohturn.c."""

    _fields_ = (
        ("plant", _ptr), ("words", _ptr), ("position_output", _u32), ("record", _u32),
        ("irq", _i32), ("reserved", _u32),
        ("count", _u64), ("period_numerator", _u64), ("period_denominator", _u64),
        ("track", _i64), ("pes", _i64),
        ("log_cycles", ctypes.POINTER(_u64)), ("log_positions", ctypes.POINTER(_f64)),
        ("log_tracks", ctypes.POINTER(_i64)), ("log_pes", ctypes.POINTER(_i64)),
        ("log_len", _u64), ("log_cap", _u64), ("native_marks", _u64),
        ("wake_cycle", _u64), ("wake_sequence", _u64), ("wake_draws", _u64),
        ("wake_held", _u32), ("reserved1", _u32),
    )


class NativeMark:
    """A servo demodulator's marks fired in C (``ServoDemodulator.native_turn``), and the
    native wake's source of them (in ``NativeWake.sources``)."""

    def __init__(self, library: ctypes.CDLL, servo: ServoDemodulator,
                 runner: NativeZohRunner, position_output: int) -> None:
        self.record = record = TurnServo()
        record.plant = ctypes.addressof(runner.native)
        record.words = ctypes.addressof(servo.registers.words)
        record.position_output = position_output
        record.record = int(servo.record)
        irq = servo.irq_line
        record.irq = 16 + irq.number if irq is not None else -1
        record.period_numerator = servo.period_cycles.numerator
        record.period_denominator = servo.period_cycles.denominator
        self._logs = ((_u64 * LOG_ITEMS)(), (_f64 * LOG_ITEMS)(), (_i64 * LOG_ITEMS)(),
                      (_i64 * LOG_ITEMS)())
        record.log_cycles = ctypes.cast(self._logs[0], ctypes.POINTER(_u64))
        record.log_positions = ctypes.cast(self._logs[1], ctypes.POINTER(_f64))
        record.log_tracks = ctypes.cast(self._logs[2], ctypes.POINTER(_i64))
        record.log_pes = ctypes.cast(self._logs[3], ctypes.POINTER(_i64))
        record.log_cap = LOG_ITEMS
        self._fire_address = ctypes.cast(library.zt_fire_mark, ctypes.c_void_p).value or 0
        self.name = f"{servo.name} marks"
        self._servo = servo
        self._runner = runner

    def usable(self) -> bool:
        """Whether C may fire the marks now (the runner still holds the plant in C)."""
        return self._runner.is_native

    # --- the native wake's source ---------------------------------------------------

    def serves(self, event: Any) -> bool:
        """Whether ``event`` is the servo's next mark, which the wake can fire."""
        servo = self._servo
        return event is servo.wake_event and servo.wake_capable()

    def hand_over(self, source: Any) -> bool:
        """Lend the marks to the wake, in ``source`` (a WakeSourceRecord): C goes on from
        the servo's count and last latch; False when it cannot now."""
        servo = self._servo
        event = servo.hand_to_wake()
        if event is None:
            return False
        record = self.record
        record.count, record.track, record.pes = servo.count, servo.track, servo.pes
        record.log_len, record.record = 0, int(servo.record)
        record.wake_cycle, record.wake_sequence = event
        record.wake_held = 1
        source.lend(record, self._fire_address,
                    ("wake_cycle", "wake_sequence", "wake_draws", "wake_held"), record.irq)
        return True

    def take_back(self) -> None:
        """Fold in the marks the wake fired, and put the next mark back."""
        self._servo.take_back_from_wake()

    def marks_fired(self) -> WakeMarks:
        """What C did since the hand-over (for the servo's take-back); C fires no more."""
        record = self.record
        record.wake_held = 0
        count = int(record.log_len)
        record.log_len = 0
        cycles, positions, tracks, pes = self._logs
        samples = list(zip(cycles[:count], positions[:count], tracks[:count], pes[:count],
                           strict=True))
        return WakeMarks(int(record.count), int(record.track), int(record.pes), samples,
                         int(record.wake_cycle), int(record.wake_sequence))


def native_dac(library: ctypes.CDLL, dac: Dac, runner: NativeZohRunner,
               input_index: int) -> TurnDac:
    """The record with which ``zt_dac_store`` applies ``dac``'s DR stores (set as
    ``dac.native``, so every Python access folds it in first)."""
    record = TurnDac(enabled=dac.bank.values[0x00] & 1, code=dac.bank.values[0x04],
                     ok=1, input=input_index, reference_V=float(dac.reference_V))
    logs = ((_u64 * LOG_ITEMS)(), (_f64 * LOG_ITEMS)())
    record.log_cycles = ctypes.cast(logs[0], ctypes.POINTER(_u64))
    record.log_volts = ctypes.cast(logs[1], ctypes.POINTER(_f64))
    record.log_cap = LOG_ITEMS
    record.plant = ctypes.addressof(runner.native)
    record._logs = logs  # kept with the record
    return record


def _plain_dac(dac: Any) -> bool:
    # The DR store zt_dac_store repeats: Dac's own, without faults or settling.
    return (type(dac) is Dac and dac.native is None and not dac.has_faults
            and "write" not in vars(dac) and dac.direct_dr_store() is not None)


def native_turn_for(simulation: Any) -> list[Any]:
    """Serve the marks and DAC writes of ``simulation`` in C where they qualify (see the
    module docstring); returns the records made (empty: none)."""
    runner = simulation.runner
    if not isinstance(runner, NativeZohRunner) or turn_mode() != "all":
        return []
    library = turn_library()
    if library is None:
        return []
    check_layouts(library, "_zohturn.c", {"zt_sizeof_dac": TurnDac,
                                          "zt_sizeof_servo": TurnServo})
    made: list[Any] = []
    timed = simulation.timed_writes
    # The wake fires a servo's marks when its interrupt pends into this CPU's NVIC.
    wake, pend = simulation.cpu.wake, simulation.cpu.scs.state.pend
    for device in simulation.devices.values():
        sink = getattr(device, "sink", None)
        if timed is not None and isinstance(sink, PlantInputPort) and \
                sink.runner is runner and _plain_dac(device):
            record = native_dac(library, device, runner, sink.index)
            if timed.apply_natively(device.base + 0x04,
                                    ctypes.cast(library.zt_dac_store, ctypes.c_void_p).value,
                                    ctypes.addressof(record)):
                device.native = record
                made.append(record)
        source = getattr(device, "source", None)
        if isinstance(device, ServoDemodulator) and isinstance(source, PlantOutputPort) \
                and source.runner is runner and type(device) is ServoDemodulator:
            period = device.period_cycles
            if period.numerator < 2**32 and period.denominator < 2**32:
                mark = NativeMark(library, device, runner, source.index)
                device.native_turn = mark
                made.append(mark)
                if wake is not None and (device.irq_line is None or
                                         device.irq_line.pend_exception == pend):
                    wake.sources.append(mark)
    if made:
        simulation.cpu.mmio.forget_routes()
    return made
