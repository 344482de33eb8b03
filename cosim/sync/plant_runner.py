"""The plant in lockstep with the CPU.

The plant is advanced exactly to the instant of every peripheral access and event, with
its inputs held in between (zero-order hold). Events the firmware can observe (wired to a
pin or an interrupt) are found ahead of time: before the CPU runs on, the plant is
simulated tentatively to the next scheduled instant, and the first wired crossing becomes
a scheduled event, so the CPU stops at exactly that cycle. Time is integer CPU cycles;
seconds are derived from them (``cycles / clock_hz``) and never decide ordering.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from cosim.analog.plant import Plant
from cosim.analog.solvers.base import as_float_array
from cosim.iss.scheduler import CycleScheduler, ScheduledEvent

EventSink = Callable[[int, bool], None]  # (cycle, level after the crossing)
LOOKAHEAD_PRIORITY = -1  # plant events fire before peripheral events at the same cycle
_IDENTITY_ON_INPUTS = Plant.on_inputs


@dataclass(frozen=True)
class PlantEventRecord:
    """A located plant event: the cycle the CPU saw it, its exact time and name."""

    cycle: int
    time_s: float
    name: str


class PlantRunner:
    """Owns the plant's state, inputs and solver; advances on demand."""

    def __init__(self, plant: Any, solver: Any, clock_hz: int, scheduler: CycleScheduler,
                 *, lookahead_cycles: int) -> None:
        self.plant = plant
        self.solver = solver  # sets _advance_quiet too
        self.clock_hz = clock_hz
        self._scheduler = scheduler
        self.lookahead_cycles = lookahead_cycles
        self._event_sinks: dict[str, list[EventSink]] = {}
        self._levels: dict[str, bool] = {}
        self._directions: dict[str, int] = {}
        self._lookahead: ScheduledEvent | None = None
        self.on_commit: list[Callable[[int], None]] = []
        # The plant's discrete modes as built: every reset starts from them again.
        self._initial_snapshot = plant.snapshot()
        self.reset()

    def reset(self) -> None:
        """Initial state and modes, inputs zero, time zero."""
        if self._lookahead is not None:
            self._lookahead.cancel()
            self._lookahead = None
        self.plant.restore(self._initial_snapshot)
        self.time_s = 0.0
        self.cycles = 0
        self.state = np.asarray(self.plant.initial_state(), dtype=float)
        self.inputs = np.zeros(len(self.plant.inputs))
        self.state = np.asarray(self.plant.on_inputs(0.0, self.state, self.inputs), dtype=float)
        self.events: list[PlantEventRecord] = []
        self.syncs = 0
        self._output_values: list[float] | None = None
        for name in self._event_sinks:
            self._levels[name] = self._initial_level(name)

    def _initial_level(self, name: str) -> bool:
        return self.plant.event_value(name, 0.0, self.state, self.inputs) > 0

    def connect_event(self, name: str, sink: EventSink) -> None:
        """Call ``sink(cycle, level)`` at each crossing of plant event ``name``."""
        specs = {e.name: e for e in self.plant.events()}
        if name not in specs:
            raise KeyError(f"{type(self.plant).__name__} has no event {name!r} "
                           f"(known: {list(specs)})")
        self._directions[name] = specs[name].direction
        self._event_sinks.setdefault(name, []).append(sink)
        self._levels[name] = self._initial_level(name)

    @property
    def solver(self) -> Any:
        """The solver that advances the plant."""
        return self._solver

    @solver.setter
    def solver(self, solver: Any) -> None:
        self._solver = solver
        # Its shortcut for an interval without events (ZohSolver.advance_quiet): the state
        # at the end, or None to take ``advance``.
        self._advance_quiet: Callable[..., np.ndarray | None] | None = getattr(
            solver, "advance_quiet", None)
        # Whether it also leaves the outputs at its end state (``quiet_outputs``).
        self._quiet_outputs = hasattr(solver, "quiet_outputs")

    # --- advancing ------------------------------------------------------------------

    def seconds(self, cycles: int) -> float:
        """Simulated seconds at a cycle count."""
        return cycles / self.clock_hz

    def advance_to(self, cycles: int) -> None:
        """Integrate the plant to the instant of ``cycles`` with the inputs held."""
        if cycles <= self.cycles:
            return
        target_s = cycles / self.clock_hz
        quiet = self._advance_quiet
        outputs: list[float] | None = None
        if quiet is not None and self.time_s < target_s:
            # No event on the way (the common case): the solver's result in one call.
            state = quiet(self.plant, self.time_s, self.state, self.inputs, target_s)
            if state is not None:
                self.time_s = target_s
                self.state = state
                if self._quiet_outputs:  # the outputs there too, when the solver has them
                    outputs = self._solver.quiet_outputs
        while self.time_s < target_s:
            time_s, state, located = self.solver.advance(
                self.plant, self.time_s, self.state, self.inputs, target_s, stop_at_event=True)
            self.time_s, self.state = time_s, as_float_array(state)
            self._output_values = None  # an event sink may read the outputs at the event
            for event in located:
                self._notify(event.name, event.time_s, cycles)
            if not located:
                break
        self.time_s = target_s
        self.cycles = cycles
        self.syncs += 1
        self._output_values = outputs
        for listener in self.on_commit:
            listener(cycles)

    def _notify(self, name: str, time_s: float, limit_cycles: int) -> None:
        cycle = min(limit_cycles, max(self.cycles, math.ceil(time_s * self.clock_hz)))
        self.events.append(PlantEventRecord(cycle, time_s, name))
        sinks = self._event_sinks.get(name)
        if not sinks:
            return
        direction = self._directions[name]
        if direction == 0:
            levels = [not self._levels[name]]  # each crossing flips the function's sign
            self._levels[name] = levels[0]
        else:
            # A one-way event is a pulse: to the crossing's side and straight back.
            levels = [direction > 0, direction < 0]
        for level in levels:
            for sink in sinks:
                sink(cycle, level)

    def output_values(self) -> list[float]:
        """Every plant output at the committed instant, as floats (the caller must not
        modify the list).

        Computed once per instant: the trace recorder and a port reading the same sync
        share one call of ``plant.output``.
        """
        values = self._output_values
        if values is None:
            values = as_float_array(self.plant.output(self.time_s, self.state,
                                                      self.inputs)).tolist()
            self._output_values = values
        return values

    def output(self, index: int) -> float:
        """Plant output ``index`` at the committed instant."""
        return self.output_values()[index]

    def outputs(self) -> np.ndarray:
        """Every plant output at the committed instant (a new array)."""
        return np.array(self.output_values())

    def set_input(self, index: int, value: float, cycles: int) -> None:
        """Change input ``index`` at ``cycles`` (after advancing to that instant)."""
        self.advance_to(cycles)
        if self.inputs[index] == value:
            return
        self.inputs = self.inputs.copy()
        self.inputs[index] = value
        if getattr(type(self.plant), "on_inputs", None) is not _IDENTITY_ON_INPUTS:
            self.state = as_float_array(self.plant.on_inputs(self.time_s, self.state,
                                                             self.inputs))
        self._output_values = None
        if self._event_sinks or self._lookahead is not None:  # else nothing to look for
            self.schedule_lookahead(cycles)

    # --- looking ahead for observable events -------------------------------------------

    def schedule_lookahead(self, now_cycles: int) -> None:
        """Find the next wired event up to the next scheduled instant and schedule it."""
        if self._lookahead is not None:
            self._lookahead.cancel()
            self._lookahead = None
        if not self._event_sinks:
            return
        horizon = now_cycles + self.lookahead_cycles
        upcoming = self._scheduler.next_cycle()
        if upcoming is not None and now_cycles < upcoming < horizon:
            horizon = upcoming
        self.advance_to(now_cycles)
        snapshot = self.plant.snapshot()
        time_s, state = self.time_s, self.state.copy()
        horizon_s = horizon / self.clock_hz
        first: float | None = None
        while time_s < horizon_s and first is None:
            time_s, state, located = self.solver.advance(
                self.plant, time_s, state, self.inputs, horizon_s, stop_at_event=True)
            for event in located:
                if event.name in self._event_sinks:
                    first = event.time_s
                    break
            if not located:
                break
        self.plant.restore(snapshot)
        if first is not None:
            at = max(now_cycles, math.ceil(first * self.clock_hz))
            self._lookahead = self._scheduler.schedule(at, self._on_lookahead,
                                                       priority=LOOKAHEAD_PRIORITY,
                                                       name="plant event")
        else:
            self._lookahead = self._scheduler.schedule(horizon, self._on_lookahead,
                                                       priority=LOOKAHEAD_PRIORITY,
                                                       name="plant lookahead")

    def _on_lookahead(self, cycle: int) -> None:
        self._lookahead = None
        self.advance_to(cycle)
        self.schedule_lookahead(cycle)
