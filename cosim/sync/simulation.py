"""The Simulation: one CPU, its peripherals and a plant on one integer time base.

The tick is one core clock cycle: every peripheral clock on these boards divides the core
clock, so every event falls on a tick, and plant crossings are seen at the first cycle
at or after them. Seconds are derived (``cycles / clock_hz``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from cosim.analog.plant import UnknownNameError
from cosim.iss.board import Board, load_board
from cosim.iss.cpu import Cpu, RunResult, StopKind
from cosim.iss.elf import ElfImage
from cosim.iss.peripherals.device import RegisterDevice
from cosim.iss.peripherals.factory import build_peripherals, port_names
from cosim.iss.peripherals.gpio import GpioPort
from cosim.iss.peripherals.uart import Uart
from cosim.sync.fastgpio import fast_gpio_for
from cosim.sync.fastio import fast_io_for
from cosim.sync.native_plant import make_runner
from cosim.sync.native_stepper import make_stepper_runner
from cosim.sync.native_turn import native_turn_for
from cosim.sync.native_zoh import NativeZohRunner
from cosim.sync.plant_runner import PlantRunner
from cosim.sync.ports import PlantInputPort, PlantOutputPort
from cosim.sync.recording import Recorder, RecordingError
from cosim.sync.sampling import PeriodicSampler
from cosim.sync.timed_writes import timed_writes_for
from cosim.sync.trace import Trace

EVENT_PREFIX = "event:"
SOURCE_KINDS = ("adc", "encoder", "servo")  # peripherals whose ports read the plant
DEFAULT_LOOKAHEAD_S = 1e-3


def _native_pages_of(device: Any, lookups: Sequence[Callable[[int], Any]]) -> Any:
    """The native page lookup for ``device``: its own (``native_pages``, as the servo
    demodulator's) before those of ``lookups`` (the C-timed writes', the fast peripheral
    path's, the GPIO write path's), in that order."""
    own = getattr(device, "native_pages", None)
    chain = ([own] if own is not None else []) + list(lookups)
    if not chain:
        return None
    return lambda page: next((found for lookup in chain
                              if (found := lookup(page)) is not None), None)


class WiringError(ValueError):
    """A wiring entry names a port or plant signal that does not exist."""


class Simulation:
    """Firmware on a board, wired to a plant, run in exact lockstep.

    ``wiring`` maps peripheral ports to plant signals: ``{"ADC0.ch0": "v_out"}`` (an
    output sampled by a channel), ``{"DAC0.out": "v_in"}`` or ``{"GPIOA.2": "valve"}``
    (an input driven by the peripheral), ``{"GPIOB.0": "event:end_stop"}`` (a pin
    following a plant event) and ``{"IRQ7": "event:index"}`` (an interrupt at each
    crossing). ``trace`` names what to record (see :mod:`cosim.sync.recording`):
    ``plant.v_out``, ``pin.GPIOA.2``, ``irq.SysTick``, ``reg.TIM0.CNT``, ``fw.counter``;
    the last two are sampled every ``trace_period_s``. Plant outputs are recorded at every
    synchronisation; ``plant_sample_period_s`` adds one every period (a plant coasting
    while the firmware leaves it alone is then still drawn smoothly). ``{"ENC0.angle":
    "theta"}`` feeds
    an encoder a plant output in radians. ``uart`` connects endpoints to UARTs:
    ``{"UART0": [ScriptedRx(...), ConsoleTx()]}`` (see :mod:`cosim.sync.uart_links`).
    """

    def __init__(self, board: Board | str, firmware: ElfImage | str | Path,
                 plant: Any = None, *, wiring: Mapping[str, str] | None = None,
                 solver: Any = None, console: Callable[[str], None] | None = None,
                 clock_kind: str | None = None, lookahead_s: float = DEFAULT_LOOKAHEAD_S,
                 trace: Iterable[str] = (), trace_period_s: float | None = None,
                 plant_sample_period_s: float | None = None,
                 uart: Mapping[str, Any] | None = None) -> None:
        self.board = board if isinstance(board, Board) else load_board(board)
        image = firmware if isinstance(firmware, ElfImage) else ElfImage.load(firmware)
        self.cpu = Cpu(self.board, image, console=console, clock_kind=clock_kind)
        self.plant = plant
        self.trace = Trace(self.board.clock_hz)
        self.runner: PlantRunner | None = None
        if plant is not None:
            from cosim.analog.solvers import choose_solver

            chosen = solver if solver is not None and not isinstance(solver, str) else \
                choose_solver(plant, solver)
            lookahead_cycles = round(lookahead_s * self.board.clock_hz)
            self.runner = make_stepper_runner(
                plant, chosen, self.board.clock_hz, self.cpu.scheduler,
                lookahead_cycles=lookahead_cycles) or make_runner(
                plant, chosen, self.board.clock_hz, self.cpu.scheduler,
                lookahead_cycles=lookahead_cycles)
        self.wiring = dict(wiring or {})
        ports, event_wiring = self._resolve_wiring()
        self.devices: dict[str, RegisterDevice] = build_peripherals(
            self.board, self.cpu.scheduler, self.cpu.scs.state.pend, ports)
        self.fastio = fast_io_for(self.cpu, self.runner)
        self.fastgpio = fast_gpio_for(self.cpu, self.runner)
        for device in self.devices.values():
            if self.fastio is not None:
                self.fastio.serve(device)
            if self.fastgpio is not None:
                self.fastgpio.serve(device)
        self.timed_writes = timed_writes_for(self.cpu)
        for device in self.devices.values():
            if self.timed_writes is not None:
                self.timed_writes.serve(device)
        lookups = [path.native_pages for path in (self.timed_writes, self.fastio, self.fastgpio)
                   if path is not None]
        for device in self.devices.values():
            self.cpu.attach(device, _native_pages_of(device, lookups))
        self._connect_events(event_wiring)
        self._connect_uarts(uart or {})
        if self.fastgpio is not None:
            self.trace.add_settler(self.fastgpio.flush)
        self.recorder = Recorder(self.trace, self.cpu, self.devices, self.runner, plant)
        for name in trace:
            self.recorder.add(name)
        if isinstance(self.runner, NativeZohRunner):
            self.trace.add_settler(self.runner.flush_native)  # its logged commits
        self.native_turn = native_turn_for(self)  # the servo mark's turn in C
        self._sample_period_cycles = 0
        self._sampler: PeriodicSampler | None = None
        self._start_hooks: list[Callable[[], None]] = []
        if self.recorder.needs_sampling:
            if trace_period_s is None or trace_period_s <= 0:
                raise RecordingError("tracing reg.* or fw.* names needs trace_period_s > 0")
            self._sample_period_cycles = max(1, round(trace_period_s * self.board.clock_hz))
            sampler = self._sampler = PeriodicSampler(self.recorder, self.cpu,
                                                      self._sample_period_cycles)
            self.trace.add_settler(lambda: sampler.catch_up(self.cpu.cycles))
        self._plant_sample_cycles = 0
        if plant_sample_period_s is not None and self.runner is not None:
            if plant_sample_period_s <= 0:
                raise RecordingError("plant_sample_period_s must be > 0")
            self._plant_sample_cycles = max(1, round(plant_sample_period_s
                                                     * self.board.clock_hz))
        self._start()

    # --- wiring -------------------------------------------------------------------

    def _plant_index(self, what: str, name: str) -> int:
        # The plant's own lookup names the plant, the signal and the known ones.
        try:
            index: int = getattr(self.plant, f"index_of_{what}")(name)
        except UnknownNameError as error:
            raise WiringError(str(error)) from None
        return index

    def _resolve_wiring(self) -> tuple[dict[str, Any], list[tuple[str, str]]]:
        # Which way a port points depends on its peripheral: ADC channels and the encoder
        # read plant outputs; DAC, GPIO and PWM outputs drive plant inputs.
        kinds = {name: spec.kind for spec in self.board.peripherals
                 for name in port_names(spec)}
        known_ports = set(kinds)
        ports: dict[str, Any] = {}
        events: list[tuple[str, str]] = []
        for port, target in self.wiring.items():
            if self.runner is None:
                raise WiringError(f"wiring {port!r} needs a plant, and none was given")
            if target.startswith(EVENT_PREFIX):
                if not (port in known_ports or port.startswith("IRQ")):
                    raise WiringError(f"unknown port {port!r} (known: {sorted(known_ports)})")
                events.append((port, target[len(EVENT_PREFIX):]))
            elif port not in known_ports:
                raise WiringError(f"unknown port {port!r} (known: {sorted(known_ports)})")
            elif kinds[port] in SOURCE_KINDS:
                index = self._plant_index("output", target)
                ports[port] = PlantOutputPort(self.runner, index)
            else:
                index = self._plant_index("input", target)
                ports[port] = PlantInputPort(self.runner, index)
        return ports, events

    def _connect_uarts(self, endpoints: Mapping[str, Any]) -> None:
        for name, attached in endpoints.items():
            device = self.devices.get(name)
            if not isinstance(device, Uart):
                uarts = sorted(n for n, d in self.devices.items() if isinstance(d, Uart))
                raise WiringError(f"{name!r} is not a UART (UARTs: {uarts})")
            for endpoint in attached if isinstance(attached, list | tuple) else [attached]:
                device.connect(endpoint, self.cpu.cycles)

    def _connect_events(self, event_wiring: list[tuple[str, str]]) -> None:
        for port, event in event_wiring:
            assert self.runner is not None
            if port.startswith("IRQ"):
                self.runner.connect_event(event, self._irq_sink(int(port[3:])))
                continue
            name, pin = port.rsplit(".", 1)
            device = self.devices[name]
            if not isinstance(device, GpioPort):
                raise WiringError(f"{port!r}: only GPIO pins and IRQs follow plant events")
            self.runner.connect_event(event, self._pin_sink(device, int(pin)))

    def _irq_sink(self, irq: int) -> Callable[[int, bool], None]:
        pend = self.cpu.scs.state.pend
        return lambda _cycle, _level: pend(16 + irq)

    @staticmethod
    def _pin_sink(port: GpioPort, pin: int) -> Callable[[int, bool], None]:
        return lambda cycle, level: port.set_input(pin, level, cycle)

    def add_start_hook(self, hook: Callable[[], None]) -> None:
        """Call ``hook()`` now and after every reset, to schedule what a run starts with
        (a testbench's stimuli)."""
        self._start_hooks.append(hook)
        hook()

    def _start(self) -> None:
        for hook in self._start_hooks:
            hook()
        if self.runner is not None:
            self.runner.reset()
            self.runner.schedule_lookahead(0)
        if self._sampler is not None:
            self._sampler.start(0)
        if self.runner is not None and self._plant_sample_cycles:
            # A synchronisation is what records the plant's outputs.
            self._every(self._plant_sample_cycles, self._plant_sample_cycles,
                        self.runner.advance_to, "plant sample")

    def _every(self, first_cycle: int, period_cycles: int, action: Callable[[int], None],
               name: str) -> None:
        """Run ``action(cycle)`` at ``first_cycle`` and every ``period_cycles`` after."""
        def fire(cycle: int) -> None:
            action(cycle)
            self.cpu.scheduler.schedule(cycle + period_cycles, fire, name=name)

        self.cpu.scheduler.schedule(first_cycle, fire, name=name)

    # --- running --------------------------------------------------------------------

    @property
    def cycles(self) -> int:
        """Core cycles since reset: the simulation's integer time."""
        return self.cpu.cycles

    @property
    def time_s(self) -> float:
        """Simulated seconds since reset."""
        return self.cpu.cycles / self.board.clock_hz

    def run(self, until_s: float | None = None, *, until_cycles: int | None = None,
            sync_plant: bool = True) -> RunResult:
        """Run until the firmware exits, or until the given simulated time.

        The plant is then synchronised to the CPU's cycle (which the trace records).
        ``sync_plant=False`` leaves it at its last synchronisation: a run continued in
        pieces then synchronises, and so records and rounds, exactly where an unbroken
        run would (see :meth:`sync_plant`).
        """
        if until_s is not None:
            until_cycles = round(until_s * self.board.clock_hz)
        result = self.cpu.run(until_cycles=until_cycles)
        if self._sampler is not None:
            self._sampler.catch_up(self.cpu.cycles)
        if sync_plant:
            self.sync_plant()
        return result

    def sync_plant(self) -> None:
        """Advance the plant to the CPU's cycle (a synchronisation; nothing if it is there)."""
        if self.runner is not None:
            self.runner.advance_to(self.cpu.cycles)

    def run_until(self, predicate: Callable[[Simulation], bool], *, every_s: float,
                  limit_s: float) -> bool:
        """Run in steps of ``every_s`` until ``predicate(self)`` holds; False at the limit."""
        step = max(1, round(every_s * self.board.clock_hz))
        limit = round(limit_s * self.board.clock_hz)
        while self.cycles < limit:
            result = self.run(until_cycles=min(limit, self.cycles + step))
            if predicate(self):
                return True
            if result.stop is not StopKind.CYCLE_LIMIT:
                return False
        return predicate(self)

    def step(self) -> RunResult:
        """Run to the next scheduled event and process it (SimPy's ``step``)."""
        upcoming = self.cpu.scheduler.next_cycle()
        return self.run(until_cycles=upcoming if upcoming is not None else None)

    def reset(self) -> None:
        """Reset the CPU, every peripheral and the plant; time restarts at 0, and so does
        the trace (its channels stay, their samples go)."""
        self.cpu.reset()
        self.trace.clear()
        self._start()
