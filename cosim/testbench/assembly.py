"""From a checked Testbench to a ready Simulation: board, firmware, plant, wiring, stimuli.

Every failure becomes a TestbenchError naming the file and the key that caused it.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from cosim.analog.plant import Plant, PlantParameterError
from cosim.analog.solvers import SOLVER_NAMES
from cosim.iss.board import Board, BoardError, load_board
from cosim.iss.elf import ElfError, ElfImage
from cosim.iss.peripherals.factory import OPTIONS
from cosim.iss.peripherals.gpio import GpioPort
from cosim.iss.unicorn_calls import keep_char_array_types
from cosim.sync.recording import RecordingError
from cosim.sync.simulation import Simulation, WiringError
from cosim.sync.uart_links import CaptureTx, ScriptedRx
from cosim.testbench.firmware_build import FirmwareBuildError, make_program
from cosim.testbench.schema import Stimulus, Testbench, TestbenchError
from cosim.units import UnitError, convert


def _error(bench: Testbench, key: str, message: str) -> TestbenchError:
    return TestbenchError(f"{bench.path.name}: {key}: {message}")


def resolve_board(bench: Testbench) -> Board:
    """The board, with the testbench's peripheral options and seed applied."""
    name = bench.board
    try:
        board = load_board(bench.folder / name if name.endswith(".toml") else name)
    except BoardError as error:
        raise _error(bench, "[testbench] board", str(error)) from None
    by_name = {spec.name: spec for spec in board.peripherals}
    for device, options in bench.peripherals.items():
        if device not in by_name:
            raise _error(bench, f"[peripherals.{device}]", f"board {board.name} has no "
                         f"peripheral {device!r} (peripherals: {', '.join(by_name)})")
        allowed = OPTIONS[by_name[device].kind]
        for key in options:
            if key not in allowed:
                raise _error(bench, f"[peripherals.{device}] {key}", "unknown option "
                             f"(expected one of {', '.join(sorted(allowed)) or 'none'})")
    specs = []
    for spec in board.peripherals:
        options = dict(spec.options)
        if "seed" in OPTIONS[spec.kind]:
            options.setdefault("seed", bench.seed)
        options.update(bench.peripherals.get(spec.name, {}))
        specs.append(replace(spec, options=options))
    return replace(board, peripherals=tuple(specs))


def build_firmware(bench: Testbench, board: Board) -> Path:
    """Make the testbench's firmware if it is stale (the Makefile knows); the ELF path."""
    if bench.elf is not None:
        if not bench.elf.exists():
            raise _error(bench, "[testbench] elf", f"no such file {bench.elf}")
        return bench.elf
    assert bench.firmware is not None
    try:
        return make_program(bench.firmware, board.name)
    except FirmwareBuildError as error:
        raise _error(bench, "[testbench] firmware", str(error)) from None


_IMAGES: dict[tuple[Path, int, int], ElfImage] = {}  # (path, mtime, size) -> parsed ELF
_IMAGES_KEPT = 8


def _parsed(elf: Path) -> ElfImage:
    # Parsing the line table costs tens of ms; a sweep loads the same ELF every run.
    status = elf.stat()
    key = (elf.resolve(), status.st_mtime_ns, status.st_size)
    image = _IMAGES.get(key)
    if image is None:
        if len(_IMAGES) >= _IMAGES_KEPT:
            _IMAGES.pop(next(iter(_IMAGES)))
        image = _IMAGES[key] = ElfImage.load(elf)
    return image


def load_image(bench: Testbench, elf: Path) -> ElfImage:
    """The ELF with the testbench's ``[globals]`` written into its initial data."""
    try:
        image = _parsed(elf)
    except OSError as error:
        raise _error(bench, "[testbench] firmware", f"cannot read {elf}: {error.strerror}") \
            from None
    except ElfError as error:
        raise _error(bench, "[testbench] firmware", str(error)) from None
    try:
        return image.with_initial_values(bench.globals) if bench.globals else image
    except ElfError as error:
        raise _error(bench, "[globals]", str(error)) from None


def plant_class(bench: Testbench) -> type[Plant]:
    """The model class: a module of cosim.analog.models (its MODEL), or ``module:Class``."""
    assert bench.plant is not None
    model = bench.plant.model
    module_name, _, attribute = model.partition(":")
    if not attribute:
        module_name, attribute = f"cosim.analog.models.{model}", "MODEL"
    try:
        found = getattr(importlib.import_module(module_name), attribute)
    except (ImportError, AttributeError):
        raise _error(bench, "[plant] model", f"no plant model {model!r} (a module of "
                     "cosim.analog.models with a MODEL class, or 'package.module:Class')") \
            from None
    if not (isinstance(found, type) and issubclass(found, Plant)):
        raise _error(bench, "[plant] model", f"{model!r} is not a Plant class")
    return found


def build_plant(bench: Testbench) -> Plant | None:
    """The plant with the testbench's parameters converted to the declared units."""
    if bench.plant is None:
        return None
    cls = plant_class(bench)
    declared = getattr(cls, "parameters", {})
    values: dict[str, float] = {}
    for name, written in bench.plant.parameters.items():
        key = f"[plant.parameters] {name}"
        if name not in declared:
            raise _error(bench, key, f"{cls.__name__} has no parameter {name!r}; known "
                         f"parameters: {', '.join(sorted(declared)) or 'none'}")
        try:
            values[name] = convert(written, declared[name].unit)
        except UnitError as error:
            raise _error(bench, key, str(error)) from None
    try:
        return cls(**values)
    except PlantParameterError as error:
        raise _error(bench, "[plant.parameters]", str(error)) from None


def build_simulation(bench: Testbench, trace_names: list[str], *,
                     console: Callable[[str], None] | None = None,
                     clock_kind: str | None = None) -> tuple[Simulation, dict[str, CaptureTx]]:
    """The Simulation of one run, and a capture of every UART's transmitted bytes."""
    board = resolve_board(bench)
    image = load_image(bench, build_firmware(bench, board))
    plant = build_plant(bench)
    solver = bench.plant.solver if bench.plant else None
    if solver is not None and solver not in SOLVER_NAMES:
        raise _error(bench, "[plant] solver", f"unknown solver {solver!r} (expected one of "
                     f"{', '.join(SOLVER_NAMES)})")
    uart_names = [spec.name for spec in board.peripherals if spec.kind == "uart"]
    captures = {name: CaptureTx() for name in uart_names}
    endpoints: dict[str, list[Any]] = {name: [capture] for name, capture in captures.items()}
    for stimulus in bench.stimuli:
        if stimulus.kind == "uart":
            if stimulus.target not in endpoints:
                raise _error(bench, stimulus.key, f"no UART {stimulus.target!r} (UARTs: "
                             f"{', '.join(uart_names) or 'none'})")
            endpoints[stimulus.target].append(ScriptedRx([(stimulus.at_s, stimulus.value)]))
    period = bench.trace_period_s
    keep_char_array_types()  # set-up once per process, not each run's block reads
    try:
        sim = Simulation(board, image, plant, wiring=bench.wiring, solver=solver,
                         console=console, clock_kind=clock_kind, trace=trace_names,
                         trace_period_s=period, plant_sample_period_s=bench.trace_plant_period_s,
                         uart=endpoints)
    except WiringError as error:
        raise _error(bench, "[wiring]", str(error)) from None
    except RecordingError as error:
        raise _error(bench, "[trace]", str(error)) from None
    except BoardError as error:
        raise _error(bench, "[peripherals]", str(error)) from None
    arm_stimuli(bench, sim)
    return sim, captures


def arm_stimuli(bench: Testbench, sim: Simulation) -> None:
    """Schedule the input and pin stimuli, again after every reset (UART scripts re-arm
    themselves)."""
    actions = [(stimulus, _action(bench, sim, stimulus)) for stimulus in bench.stimuli
               if stimulus.kind != "uart"]

    def arm() -> None:
        for stimulus, action in actions:
            sim.cpu.scheduler.schedule(round(stimulus.at_s * sim.board.clock_hz), action,
                                       name=f"stimulus {stimulus.target}")

    sim.add_start_hook(arm)


def _action(bench: Testbench, sim: Simulation, stimulus: Stimulus) -> Callable[[int], None]:
    if stimulus.kind == "input":
        runner, plant = sim.runner, sim.plant
        if runner is None or plant is None:
            raise _error(bench, stimulus.key, "an input stimulus needs a [plant]")
        try:
            index = plant.index_of_input(stimulus.target)
            value = convert(stimulus.value, plant.inputs[index].unit)
        except (KeyError, UnitError) as error:
            raise _error(bench, stimulus.key, str(error)) from None
        return lambda cycle: runner.set_input(index, value, cycle)
    port_name, _, pin_text = stimulus.target.rpartition(".")
    device = sim.devices.get(port_name)
    if not isinstance(device, GpioPort) or not pin_text.isdigit():
        raise _error(bench, stimulus.key, f"{stimulus.target!r} is not a GPIO pin "
                     "(write PORT.n, e.g. GPIOB.3)")
    pin, level = int(pin_text), bool(stimulus.value)
    return lambda cycle: device.set_input(pin, level, cycle)
