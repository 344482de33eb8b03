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
        self._sampled: list[_Sampled] = []
        self.paused = False  # a debugger's `monitor trace off`: plant samples stop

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
    def needs_sampling(self) -> bool:
        """True when some channel is sampled periodically."""
        return bool(self._sampled)

    def sample(self, cycle: int) -> None:
        """Record every periodically sampled channel at ``cycle``."""
        for sampled in self._sampled:
            sampled.channel.record(cycle, sampled.read(cycle))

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
        assert self._runner is not None
        if self.paused:
            return
        values = self._runner.output_values()
        select = self._select
        self._plant_group.record(cycle, values if select is None else select(values))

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
        state.observer = self._observe_exception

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
        address = image.address_of(symbol)
        uc = self._cpu.uc
        if kind == "f32":
            spec = ChannelSpec(f"fw.{symbol}", SignalKind.REAL)

            def read(_cycle: int) -> float | int:
                return float(struct.unpack("<f", bytes(uc.mem_read(address, 4)))[0])
        elif kind == "":
            spec = ChannelSpec(f"fw.{symbol}", SignalKind.INTEGER, width_bits=32)

            def read(_cycle: int) -> float | int:
                return int.from_bytes(bytes(uc.mem_read(address, 4)), "little")
        else:
            raise RecordingError(f"trace name 'fw.{symbol_spec}': type must be :f32 or none")
        self._sampled.append(_Sampled(self._trace.channel(spec), read))
