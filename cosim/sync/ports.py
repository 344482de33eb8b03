"""Peripheral ports implemented on a plant: sampling an output or driving an input
advances the plant to that exact cycle first."""

from __future__ import annotations

from cosim.sync.plant_runner import PlantRunner


class _PlantPort:
    """One signal of a plant, by its index, through the runner that owns the plant."""

    def __init__(self, runner: PlantRunner, index: int) -> None:
        self._runner = runner
        self._index = index

    @property
    def runner(self) -> PlantRunner:
        """The plant runner behind this port."""
        return self._runner

    @property
    def index(self) -> int:
        """The plant signal's index (an output's or an input's)."""
        return self._index


class PlantOutputPort(_PlantPort):
    """A plant output seen by an ADC channel (an AnalogSource)."""

    def sample_V(self, now_cycles: int) -> float:
        """The output at ``now_cycles``, in its own unit (volts for an ADC input)."""
        self._runner.advance_to(now_cycles)
        return self._runner.output(self._index)


class PlantInputPort(_PlantPort):
    """A plant input driven by a DAC, a GPIO pin or a PWM channel.

    A logic level maps to ``high_value`` or ``low_value`` (for example a valve command
    0/1 or a bridge input 0/5 V).
    """

    def __init__(self, runner: PlantRunner, index: int, *, high_value: float = 1.0,
                 low_value: float = 0.0) -> None:
        super().__init__(runner, index)
        self.high_value = high_value
        self.low_value = low_value

    def drive_V(self, now_cycles: int, value_V: float) -> None:
        """Hold the input at ``value_V`` from ``now_cycles`` on."""
        self._runner.set_input(self._index, value_V, now_cycles)

    def drive_value(self, now_cycles: int, value: float) -> None:
        """Hold the input at ``value`` from ``now_cycles`` on."""
        self._runner.set_input(self._index, value, now_cycles)

    def drive_level(self, now_cycles: int, level: bool) -> None:
        """Hold the input at the high or low value from ``now_cycles`` on."""
        value = self.high_value if level else self.low_value
        self._runner.set_input(self._index, value, now_cycles)
