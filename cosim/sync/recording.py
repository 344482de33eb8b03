"""What a Simulation records, by name, into its Trace. Nothing is recorded (or costs
anything) unless it was asked for.

Names:
  ``plant.<output>``        a plant output (real), at every synchronisation
  ``pin.<PORT>.<n>``        a GPIO pin level (digital), at every change
  ``irq.<name>``            1 while an exception is active: ``irq.SysTick``, ``irq.IRQ3``,
                            or ``irq.*`` for all; entry is the cycle the exception is taken,
                            exit the cycle its return starts
  ``reg.<DEVICE>.<REG>``    a peripheral register (32-bit integer), sampled periodically
  ``fw.<symbol>``           a firmware global by ELF symbol (32-bit integer; ``:f32`` for a
                            float), sampled periodically
Periodic samples need ``trace_period_s``; each costs one stop of the CPU.
"""

from __future__ import annotations

import ctypes
import operator
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from cosim.analog.plant import UnknownNameError
from cosim.iss.cpu import Cpu
from cosim.iss.peripherals.device import RegisterDevice
from cosim.iss.peripherals.gpio import GpioPort
from cosim.iss.system.exception_state import FIRST_EXTERNAL, exception_name
from cosim.iss.unicorn_calls import MEM_READ, engine_handle
from cosim.switches import switch_on
from cosim.sync.plant_runner import PlantRunner
from cosim.sync.trace import Channel, ChannelSpec, RealChannelGroup, SignalKind, Trace


class RecordingError(ValueError):
    """A trace name that names nothing recordable."""


@dataclass
class _Sampled:
    channel: Channel
    read: Callable[[int], float | int]


class Recorder:
    """Sets up the channels and observers for a list of trace names."""

    def __init__(self, trace: Trace, cpu: Cpu, devices: dict[str, RegisterDevice],
                 runner: PlantRunner | None, plant: Any) -> None:
        self._trace = trace
        self._cpu = cpu
        self._devices = devices
        self._runner = runner
        self._plant = plant
        self._clock_state = cpu.clock.state  # its ``cycles``: the CPU's cycle count
        # (output index, channel): one sample per sync, recorded by the group in one call;
        # _select picks the group's values from all outputs (None: they are all outputs).
        self._plant_channels: list[tuple[int, Channel]] = []
        self._plant_group = RealChannelGroup([])
        self._select: Callable[[list[float]], Sequence[float]] | None = None
        self._irq_channels: dict[int, Channel] = {}
        self._all_irqs = False
        self._sampled: list[_Sampled] = []  # reg.*: read at their cycle
        self._memory = FirmwareVariables(cpu)  # fw.*: read together
        self._paused = False

    def add(self, name: str) -> None:
        """Record ``name`` (see the module docstring for the forms)."""
        kind, _, rest = name.partition(".")
        adders = {"plant": self._add_plant, "pin": self._add_pin, "irq": self._add_irq,
                  "reg": self._add_register, "fw": self._add_firmware}
        if kind not in adders or not rest:
            raise RecordingError(f"trace name {name!r}: expected plant.<output>, "
                                 "pin.<PORT>.<n>, irq.<name>, reg.<DEVICE>.<REG> or fw.<symbol>")
        adders[kind](rest)

    @property
    def paused(self) -> bool:
        """A debugger's `monitor trace off`: plant samples stop (those a native path
        logged before are recorded first)."""
        return self._paused

    @paused.setter
    def paused(self, value: bool) -> None:
        self._trace.settle()
        self._paused = value

    @property
    def needs_sampling(self) -> bool:
        """True when some channel is sampled periodically."""
        return bool(self._sampled) or bool(self._memory.channels)

    @property
    def memory_only(self) -> bool:
        """True when every periodic channel is a firmware variable (``fw.*``), whose value
        only the core's own execution changes."""
        return not self._sampled

    def sample(self, cycle: int) -> None:
        """Record every periodically sampled channel at ``cycle``."""
        for sampled in self._sampled:
            sampled.channel.record(cycle, sampled.read(cycle))
        memory = self._memory
        if memory.channels:
            for channel, value in zip(memory.channels, memory.read(), strict=True):
                channel.record(cycle, value)

    def sample_held(self, ticks: range) -> None:
        """Record the firmware variables, as they are now, at every tick of ``ticks``
        (ticks at which memory was as it is now: the core slept since)."""
        memory = self._memory
        for channel, value in zip(memory.channels, memory.read(), strict=True):
            channel.record_held(ticks, value)

    # --- the kinds ----------------------------------------------------------------

    def _add_plant(self, output: str) -> None:
        if self._runner is None:
            raise RecordingError(f"trace name 'plant.{output}' needs a plant")
        try:
            index = self._plant.index_of_output(output)
        except UnknownNameError as error:
            raise RecordingError(str(error)) from None
        channel = self._trace.channel(ChannelSpec(f"plant.{output}", SignalKind.REAL,
                                                  self._plant.outputs[index].unit))
        if not self._plant_channels:
            self._runner.on_commit.append(self._record_plant)
        self._plant_channels.append((index, channel))
        self._plant_group = RealChannelGroup([channel for _, channel in self._plant_channels])
        indices = [index for index, _ in self._plant_channels]
        if indices == list(range(len(self._plant.outputs))):
            self._select = None
        else:
            pick = operator.itemgetter(*indices)
            self._select = (lambda values: (pick(values),)) if len(indices) == 1 else pick

    def _record_plant(self, cycle: int) -> None:
        # Reads only the outputs at the commit: a native runner may call it later.
        assert self._runner is not None
        if self._paused:
            return
        values = self._runner.output_values()
        select = self._select
        self._plant_group.record(cycle, values if select is None else select(values))

    def record_plant_block(self, ticks: Sequence[int], outputs: Sequence[float],
                           stride: int) -> None:
        """What ``_record_plant`` records at each commit of a block: commit k at
        ``ticks[k]`` with every plant output at ``outputs[k * stride:(k + 1) * stride]``."""
        if self._paused:
            return
        columns = [outputs[index::stride] for index, _ in self._plant_channels]
        self._plant_group.record_block(ticks, columns)

    def _add_pin(self, pin_name: str) -> None:
        port_name, _, pin_text = pin_name.rpartition(".")
        port = self._devices.get(port_name)
        if not isinstance(port, GpioPort) or not pin_text.isdigit() or int(pin_text) > 15:
            raise RecordingError(f"trace name 'pin.{pin_name}': no GPIO pin of that name")
        pin = int(pin_text)
        channel = self._trace.channel(ChannelSpec(f"pin.{port_name}.{pin}", SignalKind.DIGITAL))
        channel.record(0, 0)

        def observe(cycle: int, changed_pin: int, level: bool) -> None:
            if changed_pin == pin:
                channel.record(cycle, int(level))

        observe.foldable_pins = 1 << pin  # type: ignore[attr-defined]  # (GpioPort)
        port.observers.append(observe)

    def _add_irq(self, which: str) -> None:
        state = self._cpu.scs.state
        if which == "*":
            self._all_irqs = True
        else:
            numbers = {exception_name(n): n for n in range(1, FIRST_EXTERNAL + state.external_irqs)}
            if which not in numbers:
                raise RecordingError(f"trace name 'irq.{which}': unknown exception "
                                     f"(known: {sorted(numbers)})")
            self._irq_channel(numbers[which])
        state.observer = _IrqObserver(self)

    def _irq_channel(self, number: int) -> Channel:
        channel = self._irq_channels.get(number)
        if channel is None:
            channel = self._trace.channel(ChannelSpec(f"irq.{exception_name(number)}",
                                                      SignalKind.DIGITAL))
            channel.record(0, 0)
            self._irq_channels[number] = channel
        return channel

    def _observe_exception(self, number: int, entering: bool) -> None:
        channel = self._irq_channels.get(number)
        if channel is None and self._all_irqs:
            channel = self._irq_channel(number)
        if channel is not None:
            channel.record(self._clock_state.cycles, int(entering))

    def observe_exception_log(self, numbers: Sequence[int], levels: Sequence[int],
                              cycles: Sequence[int]) -> None:
        """What ``_observe_exception`` records for each item of a log: exception
        ``numbers[k]`` entered (level 1) or returned (0) at ``cycles[k]``."""
        channels, all_irqs = self._irq_channels, self._all_irqs
        if numbers and numbers.count(numbers[0]) == len(numbers):  # one exception's log
            channel = channels.get(numbers[0])
            if channel is None and all_irqs:
                channel = self._irq_channel(numbers[0])
            if channel is not None:
                channel.record_levels(cycles, levels)
            return
        for number, level, cycle in zip(numbers, levels, cycles, strict=True):
            channel = channels.get(number)
            if channel is None and all_irqs:
                channel = self._irq_channel(number)
            if channel is not None:
                channel.record(cycle, level)

    def _add_register(self, register: str) -> None:
        device_name, _, register_name = register.partition(".")
        device = self._devices.get(device_name)
        if device is None:
            raise RecordingError(f"trace name 'reg.{register}': no device {device_name!r} "
                                 f"(known: {sorted(self._devices)})")
        try:
            offset = device.bank.offset_of(register_name)
        except KeyError as error:
            raise RecordingError(f"trace name 'reg.{register}': {error.args[0]}") from None
        channel = self._trace.channel(ChannelSpec(f"reg.{device_name}.{register_name}",
                                                  SignalKind.INTEGER, width_bits=32))
        self._sampled.append(_Sampled(channel, lambda cycle: device.bank.peek(offset, cycle)))

    def _add_firmware(self, symbol_spec: str) -> None:
        symbol, _, kind = symbol_spec.partition(":")
        image = self._cpu.image
        if image is None or not image.has_symbol(symbol):
            raise RecordingError(f"trace name 'fw.{symbol_spec}': the firmware has no symbol "
                                 f"{symbol!r}")
        if kind == "f32":
            spec = ChannelSpec(f"fw.{symbol}", SignalKind.REAL)
        elif kind == "":
            spec = ChannelSpec(f"fw.{symbol}", SignalKind.INTEGER, width_bits=32)
        else:
            raise RecordingError(f"trace name 'fw.{symbol_spec}': type must be :f32 or none")
        self._memory.add(self._trace.channel(spec), image.address_of(symbol), kind == "f32")


class _IrqObserver:
    """The ``irq.*`` trace's exception observer (``ExceptionState.observer``): told of one
    entry or return, or of a native log of them at once (``observe_log``, for
    ``FastReturn.flush``; ``COSIM_IRQ_LOG=0``: one call per item)."""

    __slots__ = ("_recorder", "observe_log")

    def __init__(self, recorder: Recorder) -> None:
        self._recorder = recorder
        self.observe_log = recorder.observe_exception_log if switch_on("COSIM_IRQ_LOG") \
            else None

    def __call__(self, number: int, entering: bool) -> None:
        self._recorder._observe_exception(number, entering)


class FirmwareVariables:
    """The ``fw.*`` variables of a trace, read from guest memory in one call when they lie
    close together (a sample reads several; each call through the binding costs as much
    as the rest of the sample)."""

    SPAN_BYTES = 256  # read as one range up to this size, else one by one

    def __init__(self, cpu: Cpu) -> None:
        self._uc = cpu.uc
        self._handle = engine_handle(cpu.uc)
        self.channels: list[Channel] = []
        self._fields: list[tuple[int, bool]] = []  # (address, float32)
        self._base = -1  # the start of the range read at once; -1: one by one
        self._buffer = ctypes.create_string_buffer(4)
        self._offsets: list[tuple[int, bool]] = []
        self._layout: struct.Struct | None = None
        self._order: list[int] = []
        self._base_arg = self._size_arg = ctypes.c_uint64(0)

    def add(self, channel: Channel, address: int, is_float: bool) -> None:
        """Read ``channel``'s 32-bit word at ``address`` (an IEEE float32 if ``is_float``,
        else unsigned) at every sample."""
        self.channels.append(channel)
        self._fields.append((address, is_float))
        low = min(a for a, _ in self._fields)
        high = max(a for a, _ in self._fields) + 4
        self._base = low if high - low <= self.SPAN_BYTES else -1
        self._buffer = ctypes.create_string_buffer(high - low if self._base >= 0 else 4)
        self._offsets = [(a - low, f) for a, f in self._fields]
        # One unpack of the whole range, in address order, then put in the order added.
        order = sorted(range(len(self._fields)), key=lambda k: self._fields[k][0])
        layout, at = "<", 0
        for k in order:
            offset, is_float = self._offsets[k]
            if offset < at:   # overlapping words: unpack them one by one
                layout = ""
                break
            layout += f"{offset - at}x" * (offset > at) + ("f" if is_float else "I")
            at = offset + 4
        self._layout = struct.Struct(layout) if layout else None
        self._order = [order.index(k) for k in range(len(order))]
        # ctypes arguments made once: MEM_READ converts nothing.
        self._base_arg = ctypes.c_uint64(low)
        self._size_arg = ctypes.c_uint64(len(self._buffer))

    def read(self) -> list[float | int]:
        """Every variable's present value, in the order added."""
        if self._base >= 0:
            buffer = self._buffer
            if MEM_READ(self._handle, self._base_arg, buffer, self._size_arg) == 0:
                layout = self._layout
                if layout is not None:
                    words = layout.unpack_from(buffer)
                    return [words[k] for k in self._order]
                return [_F32.unpack_from(buffer, offset)[0] if is_float
                        else _U32.unpack_from(buffer, offset)[0]
                        for offset, is_float in self._offsets]
        values: list[float | int] = []
        for address, is_float in self._fields:  # (raises the binding's error if unmapped)
            raw = bytes(self._uc.mem_read(address, 4))
            values.append(_F32.unpack(raw)[0] if is_float else _U32.unpack(raw)[0])
        return values


_F32, _U32 = struct.Struct("<f"), struct.Struct("<I")


Recorder._record_plant.foldable = True  # type: ignore[attr-defined]  # (NativeStepperRunner)
