"""The real gdb-multiarch, driven through pygdbmi (MI3), debugging firmware built with
-g against the simulated plant: breakpoints, locals and globals through DWARF, next,
step, finish and stepi, watchpoints, Ctrl-C, a frozen world at a breakpoint, the physics
watchpoint and detaching."""

from __future__ import annotations

import shutil
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from pygdbmi.gdbcontroller import GdbController

from cosim.analog.models.rlc_lowpass import RlcLowPass
from cosim.debugger.cpu_target import SimulationTarget
from cosim.debugger.server import GdbServer
from cosim.iss.cpu import StopKind
from cosim.iss.elf import ElfImage
from cosim.sync.simulation import Simulation
from tests.conftest import ROOT

Firmware = Callable[[str, str], Path]
GDB = shutil.which("gdb-multiarch")
pytestmark = pytest.mark.skipif(GDB is None, reason="gdb-multiarch is not installed")
WIRING = {"DAC0.out": "v_in", "ADC0.ch0": "v_out"}
ENDLESS_STEPS = 0xFFFF_FFFF  # control_loop.c steps (10 kHz): about five days


@dataclass
class Session:
    sim: Simulation
    target: SimulationTarget
    server: GdbServer
    gdb: GdbController

    def command(self, line: str, timeout_s: float = 10.0) -> list[dict[str, Any]]:
        """Send one MI command; return the records up to its result record."""
        records = self.gdb.write(line, timeout_sec=timeout_s, raise_error_on_timeout=False)
        deadline = time.monotonic() + timeout_s
        while not any(r["type"] == "result" for r in records) and time.monotonic() < deadline:
            records += self.gdb.get_gdb_response(timeout_sec=0.2, raise_error_on_timeout=False)
        result = [r for r in records if r["type"] == "result"]
        assert result, f"no result for {line!r}: {records}"
        assert result[-1]["message"] != "error", f"{line!r} failed: {result[-1]['payload']}"
        self._pending = [r for r in records if r["type"] != "result"]
        return records

    def stopped(self, timeout_s: float = 20.0) -> dict[str, Any]:
        """Wait for the *stopped record (with mi3 it usually follows ^running)."""
        records = getattr(self, "_pending", [])
        deadline = time.monotonic() + timeout_s
        while True:
            for record in records:
                if record["type"] == "notify" and record["message"] == "stopped":
                    self._pending = []
                    return dict(record["payload"] or {})
            if time.monotonic() > deadline:
                pytest.fail(f"the target did not stop: {records}")
            records = self.gdb.get_gdb_response(timeout_sec=0.3, raise_error_on_timeout=False)

    def value(self, expression: str) -> str:
        records = self.command(f"-data-evaluate-expression {expression}")
        return str(next(r for r in records if r["type"] == "result")["payload"]["value"])

    def console(self, line: str) -> str:
        records = self.command(f'-interpreter-exec console "{line}"')
        return "".join(str(r["payload"]) for r in records if r["type"] in ("console", "target"))


@pytest.fixture
def session(firmware: Firmware) -> Iterator[Session]:
    elf = firmware("generic-m3", "tests/debug_target")
    sim = Simulation("generic-m3", elf, RlcLowPass(), wiring=WIRING, console=lambda _t: None)
    target = SimulationTarget(sim)
    server = GdbServer(target)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    gdb = GdbController(command=[str(GDB), "--nx", "--quiet", "--interpreter=mi3", str(elf)],
                        time_to_check_for_additional_output_sec=0.2)
    active = Session(sim, target, server, gdb)
    active.command(f"-target-select remote 127.0.0.1:{server.port}", timeout_s=20)
    yield active
    gdb.exit()
    server.close()
    thread.join(timeout=10)


def test_breakpoint_local_and_global_through_dwarf(session: Session) -> None:
    session.command("-break-insert control_step")
    session.command("-exec-continue")
    stop = session.stopped()
    assert stop["reason"] == "breakpoint-hit" and stop["frame"]["func"] == "control_step"
    measured = int(session.value("measured"))
    session.command("-exec-next")
    session.stopped()
    assert int(session.value("error")) == 2048 - measured
    integral_before = int(session.value("integral"))
    session.command("-exec-next")
    session.stopped()
    assert int(session.value("integral")) == integral_before + 2048 - measured


def _line_of(text: str) -> int:
    source = (ROOT / "firmware" / "tests" / "debug_target.c").read_text().splitlines()
    return next(number for number, line in enumerate(source, 1) if text in line)


def test_next_step_finish_and_stepi(session: Session) -> None:
    call_line = _line_of("control_step((int32_t)ADC0_DR)")
    session.command(f"-break-insert debug_target.c:{call_line}")
    session.command("-exec-continue")
    assert int(session.stopped()["frame"]["line"]) == call_line
    session.command("-exec-step")
    assert session.stopped()["frame"]["func"] == "control_step"
    session.command("-exec-next")
    assert int(session.stopped()["frame"]["line"]) == _line_of("integral += error;")
    session.command("-exec-finish")
    finished = session.stopped()
    assert finished["reason"] == "function-finished" and finished["frame"]["func"] == "main"
    pc_before = int(session.value("$pc").split()[0], 0)
    cycles_before = session.sim.cpu.cycles
    session.command("-exec-step-instruction")
    session.stopped()
    assert int(session.value("$pc").split()[0], 0) != pc_before
    assert session.sim.cpu.cycles > cycles_before
    runner = session.sim.runner
    assert runner is not None and runner.cycles == session.sim.cpu.cycles


def test_watchpoint_stops_at_the_writing_instruction(session: Session) -> None:
    session.command("-break-watch steps")
    session.command("-exec-continue")
    stop = session.stopped()
    assert stop["reason"] == "watchpoint-trigger"
    assert stop["value"]["old"] == "0" and stop["value"]["new"] == "1"
    assert stop["frame"]["func"] == "control_step"


def test_monitor_time_and_plant_frozen_during_a_pause(session: Session) -> None:
    session.command("-break-insert control_step")
    session.command("-exec-continue")
    session.stopped()
    before = (session.console("monitor time"), session.console("monitor plant"))
    time.sleep(1.0)
    after = (session.console("monitor time"), session.console("monitor plant"))
    assert before == after
    assert "sim time" in before[0] and "v_out" in before[1]


def test_physics_watchpoint_stops_at_the_crossing(session: Session) -> None:
    assert "watching v_out > 1" in session.console("monitor watch-plant v_out > 1.0")
    session.command("-exec-continue")
    session.stopped()
    runner = session.sim.runner
    assert runner is not None
    crossing = next(e for e in runner.events if e.name.startswith("watch:"))
    # The firmware polls the ADC, so it halts at the first instruction boundary at or
    # after the crossing's cycle: at most one instruction (12 cycles: a divide) later.
    assert 0 <= session.sim.cpu.cycles - crossing.cycle <= 12
    assert runner.outputs()[0] >= 1.0


def test_detach_then_run_to_completion(session: Session) -> None:
    session.command("-break-insert control_step")
    session.command("-exec-continue")
    session.stopped()
    session.command("-target-detach")
    result = session.sim.run()
    assert result.stop is StopKind.EXIT and result.exit_code == 0


def test_interrupt_stops_a_free_running_target(firmware: Firmware) -> None:
    elf = firmware("generic-m3", "examples/control_loop")
    # Steps enough for days of simulated time: the interrupt, not the end, stops it,
    # however fast the simulation runs.
    endless = ElfImage.load(elf).with_initial_values({"control_steps": ENDLESS_STEPS})
    sim = Simulation("generic-m3", endless, RlcLowPass(), wiring=WIRING,
                     console=lambda _t: None)
    server = GdbServer(SimulationTarget(sim))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    gdb = GdbController(command=[str(GDB), "--nx", "--quiet", "--interpreter=mi3", str(elf)],
                        time_to_check_for_additional_output_sec=0.2)
    active = Session(sim, SimulationTarget(sim), server, gdb)
    try:
        active.command("-gdb-set mi-async on")  # so -exec-interrupt is sent while running
        active.command(f"-target-select remote 127.0.0.1:{server.port}", timeout_s=20)
        active.command("-exec-continue")
        time.sleep(0.3)
        active.command("-exec-interrupt")
        stop = active.stopped()
        assert stop.get("signal-name") == "SIGINT"
        assert 0 < sim.cpu.read_words("steps_done", 1)[0] < ENDLESS_STEPS
    finally:
        gdb.exit()
        server.close()
        thread.join(timeout=10)
