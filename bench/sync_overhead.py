"""Synchronisation overhead of the co-simulation, with the targets of the issue beside.

Prints: the cost of one plant synchronisation for a linear plant (exact ZOH) and for a
small nonlinear plant (the default adaptive solver and RK4); the cost of one MMIO access
(untimed read, timed write, timed read) from firmware; and the real-time factor of a
10 kHz control loop with four peripheral accesses per step against a second-order plant.

    .venv/bin/python bench/sync_overhead.py
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from cosim.analog.models.pendulum import Pendulum
from cosim.analog.models.rlc_lowpass import RlcLowPass
from cosim.analog.solvers import Rk4Solver, choose_solver
from cosim.iss.board import load_board
from cosim.iss.cpu import Cpu
from cosim.iss.elf import ElfImage
from cosim.iss.scheduler import CycleScheduler
from cosim.sync.plant_runner import PlantRunner
from cosim.sync.simulation import Simulation

sys.path.insert(0, str(Path(__file__).resolve().parent))
from elf_patch import patched_copy

ROOT = Path(__file__).resolve().parent.parent
FIRMWARE = ROOT / "build" / "firmware" / "generic-m3" / "examples"
CLOCK_HZ = 50_000_000
INTERVAL_CYCLES = 5_000  # 100 µs at 50 MHz: one 10 kHz control period


def sync_cost_us(plant: object, solver: object, count: int) -> float:
    """Wall µs per PlantRunner.advance_to over 100 µs intervals, input changing each time."""
    runner = PlantRunner(plant, solver, CLOCK_HZ, CycleScheduler(), lookahead_cycles=1)
    started = time.perf_counter()
    for k in range(1, count + 1):
        runner.set_input(0, 1.0 if k % 7 < 4 else 0.2, k * INTERVAL_CYCLES)
    return (time.perf_counter() - started) / count * 1e6


def mmio_cost_us(mode: int, count: int, folder: Path) -> float:
    """Wall µs per access of one kind, minus the empty loop, from mmio_bench.elf."""
    board = load_board("generic-m3")

    def run(which: int) -> float:
        elf = patched_copy(patched_copy(FIRMWARE / "mmio_bench.elf", "mmio_mode", which,
                                        folder), "mmio_count", count, folder)
        sim = Simulation(board, ElfImage.load(elf))
        started = time.perf_counter()
        sim.run()
        return time.perf_counter() - started

    return (min(run(mode) for _ in range(3)) - min(run(0) for _ in range(3))) / count * 1e6


def control_loop_real_time_factor() -> tuple[float, float, str]:
    """(simulated s per wall s, wall µs per control step, what ran natively) of 1 s of
    the 10 kHz loop."""
    sim = Simulation("generic-m3", FIRMWARE / "control_loop.elf", RlcLowPass(),
                     wiring={"DAC0.out": "v_in", "ADC0.ch0": "v_out"},
                     console=lambda _text: None)
    started = time.perf_counter()
    result = sim.run()
    wall_s = time.perf_counter() - started
    native = "native fast path off (COSIM_FASTIO=0, or not built)"
    if sim.fastio is not None:
        served, passed = sim.fastio.counts()
        returns = sim.cpu.fast_return.served() if sim.cpu.fast_return is not None else 0
        wakes = sim.cpu.wake.wakes() if sim.cpu.wake is not None else 0
        wake = (f"{wakes} of 10000 wakes native" if sim.cpu.wake is not None else
                "native wake off (COSIM_NATIVE_WAKE=0, or not built)")
        native = (f"native fast path: {served} of {served + passed} accesses on its pages, "
                  f"{returns} exception returns, {wake}")
    return result.sim_time_s / wall_s, wall_s / 10_000 * 1e6, native


def main() -> int:
    """Measure and print every figure with its target."""
    linear = sync_cost_us(RlcLowPass(), choose_solver(RlcLowPass(), None), 20_000)
    nonlinear = sync_cost_us(Pendulum(), choose_solver(Pendulum(), None), 2_000)
    nonlinear_rk4 = sync_cost_us(Pendulum(), Rk4Solver(max_step_s=10e-6), 5_000)
    print(f"sync, linear plant (RLC, ZOH):          {linear:8.1f} µs   target <= 10 µs")
    print(f"sync, nonlinear plant (pendulum, default): {nonlinear:5.1f} µs   target <= 100 µs")
    print(f"sync, nonlinear plant (pendulum, RK4):  {nonlinear_rk4:8.1f} µs   target <= 100 µs")
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        for mode, label in ((1, "untimed read"), (2, "timed write"), (3, "timed read")):
            cost_us = mmio_cost_us(mode, 20_000, folder)
            print(f"MMIO {label:<13}                     {cost_us:8.2f} µs")
    cpu = Cpu(load_board("generic-m3"))  # the native clock is what the figures used
    print(f"cycle clock: {cpu.clock.kind}")
    factor, step_us, native = control_loop_real_time_factor()
    print(f"10 kHz control loop, 4 accesses/step, RLC plant: {factor:6.2f}x real time "
          f"({step_us:.1f} µs per step)   target >= 10x")
    print(f"  {native}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
