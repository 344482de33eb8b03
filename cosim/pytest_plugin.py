"""pytest plugin ``cosim``: fixtures for firmware teams' own tests.

Installed with the package (entry point ``pytest11: cosim``), so any test can use:

``cosim_build(*sources, board="generic-m3")``
    Compiles C files against a board's startup code, linker script and headers (the
    ``firmware/`` tree of cosim) and returns the ELF path; ``cosim_build("examples/demo")``
    builds a program of ``firmware/Makefile`` instead. Each build happens once a session.
``cosim_sim(testbench, overrides={...})`` or ``cosim_sim(board=..., elf=..., plant=...)``
    A ready Simulation from a testbench file (with ``--set`` style overrides), or from a
    board, an ELF and a plant.
``cosim``
    Helpers: ``cosim.run_until(sim, predicate, within_s=...)`` returns the simulated time
    the predicate first held (and fails the test with the time reached if it never did);
    ``cosim.signal(sim, "plant.v_out")`` gives (time_s, values) arrays;
    ``cosim.assert_time(sim, at_least_s=..., at_most_s=...)`` checks the simulated time.

Example::

    def test_blink_period(cosim_build, cosim_sim, cosim):
        elf = cosim_build("blink.c", board="generic-m3")
        sim = cosim_sim(board="generic-m3", elf=elf, trace=["pin.GPIOA.0"])
        cosim.run_until(sim, lambda s: s.devices["GPIOA"].output_levels & 1, within_s=0.01)
        time_s, level = cosim.signal(sim, "pin.GPIOA.0")
"""

from __future__ import annotations

import hashlib
import subprocess
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cosim.iss.board import load_board
from cosim.iss.cpu import StopKind
from cosim.sync.simulation import Simulation
from cosim.testbench.assembly import build_simulation
from cosim.testbench.firmware_build import FIRMWARE_DIR, FirmwareBuildError, make_program
from cosim.testbench.runner import trace_names
from cosim.testbench.schema import load_testbench

_CORE_FLAGS = {
    "cortex-m0": ["-mcpu=cortex-m0", "-mthumb"],
    "cortex-m3": ["-mcpu=cortex-m3", "-mthumb"],
    "cortex-m4f": ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16"],
}


def compile_firmware(sources: list[Path], board_name: str, out_dir: Path) -> Path:
    """Compile and link ``sources`` for a board with cosim's startup and linker script;
    the ELF path. A compiler error fails with the compiler's message."""
    board = load_board(board_name)
    key = hashlib.sha256("\0".join([board.name, *(str(s.resolve()) for s in sources),
                                    *(s.read_text() for s in sources)]).encode()).hexdigest()
    elf = out_dir / f"{sources[0].stem}-{board.name}-{key[:12]}.elf"
    if elf.exists():
        return elf
    boards = FIRMWARE_DIR / "boards" / board.name
    command = ["arm-none-eabi-gcc", *_CORE_FLAGS[board.core], "-g", "-O2",
               "-ffunction-sections", "-fdata-sections",
               f"-I{FIRMWARE_DIR / 'include'}", f"-I{FIRMWARE_DIR / 'common'}", f"-I{boards}",
               *map(str, sources), str(FIRMWARE_DIR / "common" / "startup.c"),
               str(FIRMWARE_DIR / "common" / "semihost.c"),
               "--specs=nano.specs", "--specs=nosys.specs", "-nostartfiles",
               "-Wl,--gc-sections", f"-L{FIRMWARE_DIR / 'common'}",
               f"-T{boards / 'board.ld'}", "-o", str(elf)]
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        pytest.fail(f"cosim_build: compiling {', '.join(map(str, sources))} failed:\n"
                    f"{done.stderr}", pytrace=False)
    return elf


@pytest.fixture(scope="session")
def cosim_build(tmp_path_factory: pytest.TempPathFactory) -> Callable[..., Path]:
    """Builds firmware once per session; returns the ELF path (see the module doc)."""
    out_dir = tmp_path_factory.mktemp("cosim_build")

    def build(*sources: str | Path, board: str = "generic-m3") -> Path:
        if len(sources) == 1 and not str(sources[0]).endswith((".c", ".S", ".s")):
            try:
                return make_program(str(sources[0]), load_board(board).name)
            except FirmwareBuildError as error:
                pytest.fail(f"cosim_build: {sources[0]} for {board}: {error}", pytrace=False)
        return compile_firmware([Path(s) for s in sources], board, out_dir)

    return build


@pytest.fixture
def cosim_sim() -> Iterator[Callable[..., Simulation]]:
    """Makes Simulations from a testbench or from board + ELF + plant."""

    def make(testbench: str | Path | None = None, *,
             overrides: Mapping[str, Any] | None = None,
             board: str | None = None, elf: str | Path | None = None, plant: Any = None,
             **options: Any) -> Simulation:
        if testbench is not None:
            bench = load_testbench(testbench, list((overrides or {}).items()))
            return build_simulation(bench, trace_names(bench), console=lambda _t: None)[0]
        if board is None or elf is None:
            raise TypeError("cosim_sim needs a testbench, or a board and an elf")
        options.setdefault("console", lambda _text: None)
        return Simulation(board, elf, plant, **options)

    yield make


class CosimHelpers:
    """Running to conditions and reading traces in simulated time."""

    @staticmethod
    def run_until(sim: Simulation, predicate: Callable[[Simulation], Any], *,
                  within_s: float, every_s: float = 1e-4) -> float:
        """Run until ``predicate(sim)`` holds, checking every ``every_s`` (s) of simulated
        time; the simulated time (s) it held. Fails the test after ``within_s`` (s)."""
        limit = sim.cycles + round(within_s * sim.board.clock_hz)
        step = max(1, round(every_s * sim.board.clock_hz))
        while not predicate(sim):
            if sim.cycles >= limit:
                pytest.fail(f"condition not met within {within_s} s (simulated time "
                            f"{sim.time_s:.6f} s)", pytrace=False)
            result = sim.run(until_cycles=min(limit, sim.cycles + step))
            if result.stop is not StopKind.CYCLE_LIMIT and not predicate(sim):
                pytest.fail(f"the run stopped ({result.stop.value}) at {sim.time_s:.6f} s "
                            "before the condition held", pytrace=False)
        return sim.time_s

    @staticmethod
    def signal(sim: Simulation, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(time in s, values) of a recorded trace signal."""
        return sim.trace.to_arrays()[name]

    @staticmethod
    def assert_time(sim: Simulation, *, at_least_s: float | None = None,
                    at_most_s: float | None = None) -> None:
        """Fail unless the simulated time (s) lies in the bounds given."""
        if at_least_s is not None and sim.time_s < at_least_s:
            pytest.fail(f"simulated time {sim.time_s:.9f} s < {at_least_s} s", pytrace=False)
        if at_most_s is not None and sim.time_s > at_most_s:
            pytest.fail(f"simulated time {sim.time_s:.9f} s > {at_most_s} s", pytrace=False)


@pytest.fixture
def cosim() -> CosimHelpers:
    """Helpers for simulated-time assertions (see CosimHelpers)."""
    return CosimHelpers()
