"""`cosim run` on a real testbench: metrics, assertions, outputs, exit codes, determinism."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from cosim.testbench import load_testbench, run_testbench, run_variant
from cosim.testbench.runner import PROGRESS_SLICES, run_in_slices

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "testbenches" / "control_loop_rlc.toml"
SETPOINT_V = 2048 / 4095 * 3.3
Firmware = Callable[[str, str], Path]


def cosim_run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "cosim.cli", "run", *args],
                          capture_output=True, text=True, timeout=300, check=False)


@pytest.fixture(scope="module")
def short_run(firmware: Firmware):  # type: ignore[no-untyped-def]
    """The RLC loop testbench, 20 ms of it."""
    bench = load_testbench(BENCH, [("testbench.duration", "20 ms")])
    return run_variant(bench)


def test_metrics_agree_with_the_trace_they_come_from(short_run) -> None:  # type: ignore[no-untyped-def]
    time_s, v_out = short_run.trace.to_arrays()["plant.v_out"]
    metrics = short_run.metrics
    assert metrics["peak_output"] == v_out.max()
    assert metrics["final_output"] == v_out[-1]
    assert metrics["overshoot"] == pytest.approx(v_out.max() - 1.6504)
    outside = np.nonzero(np.abs(v_out - 1.6504) > 0.033)[0]
    assert metrics["settling_time"] == time_s[outside[-1] + 1]
    entries = short_run.trace.get("irq.IRQ0")
    ticks, levels = entries.ticks(), entries.values()
    starts = ticks[levels == 1]
    ends = ticks[(levels == 0) & (ticks > starts[0])]  # the channel starts with a 0 at tick 0
    count = min(len(starts), len(ends))
    assert metrics["isr_cycles_max"] == int(np.max(ends[:count] - starts[:count]))
    assert metrics["control_period"] == pytest.approx(1e-4, abs=1e-12)
    assert metrics["control_period_jitter"] == 0.0
    assert metrics["instructions"] == short_run.simulation.cpu.instructions
    assert short_run.simulation.cycles == 20e-3 * 50_000_000


def test_two_runs_record_identical_traces(short_run, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    again = run_variant(load_testbench(BENCH, [("testbench.duration", "20 ms")]))
    first = short_run.trace.write_npz(tmp_path / "a.npz").read_bytes()
    assert again.trace.write_npz(tmp_path / "b.npz").read_bytes() == first
    deterministic = {k: v for k, v in again.metrics.items()
                     if k not in ("wall_time", "real_time_factor")}
    assert deterministic == {k: short_run.metrics[k] for k in deterministic}


def test_slices_and_progress_change_nothing(short_run, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """A slice's end is no synchronisation: the sliced run (as `cosim run` drives it, with
    or without a progress callback) records the trace of one unbroken run, bit for bit."""
    bench = load_testbench(BENCH, [("testbench.duration", "20 ms")])
    unbroken = run_variant(bench, driver=lambda sim, end: sim.run(until_cycles=end))
    seen: list[float] = []
    watched = run_variant(bench, driver=run_in_slices(lambda _v, done: seen.append(done),
                                                      "default"))
    assert len(seen) == PROGRESS_SLICES and seen[-1] == 1.0
    expected = unbroken.trace.write_npz(tmp_path / "unbroken.npz").read_bytes()
    for run in (short_run, watched):
        assert run.trace.write_npz(tmp_path / "sliced.npz").read_bytes() == expected
        assert run.simulation.runner.syncs == unbroken.simulation.runner.syncs
    assert np.array_equal(short_run.simulation.runner.state, unbroken.simulation.runner.state)


def test_globals_change_the_firmware_before_it_starts(firmware: Firmware) -> None:
    bench = load_testbench(BENCH, [("globals.control_steps", 50)])
    run = run_variant(bench)
    assert "steps=50 " in run.console
    assert run.result.stop.value == "exit"
    assert run.simulation.cpu.read_words("steps_done", 1) == [50]


def test_variants_run_and_assertions_apply_per_run(tmp_path: Path, firmware: Firmware) -> None:
    text = BENCH.read_text().replace('duration = "100 ms"', 'duration = "10 ms"')
    text += '\n[variants.slow_loop]\n"plant.parameters.inductance_H" = "40 mH"\n'
    path = tmp_path / "two.toml"
    path.write_text(text)
    result = run_testbench(load_testbench(path))
    assert list(result.runs) == ["default", "slow_loop"]
    assert result.runs["slow_loop"].simulation.plant.param("inductance_H") == 0.04
    assert {a.variant for a in result.assertions} == {"default", "slow_loop"}
    assert result.runs["slow_loop"].metrics["peak_output"] != \
        result.runs["default"].metrics["peak_output"]


def test_cosim_run_writes_outputs_and_prints_json_last(tmp_path: Path,
                                                       firmware: Firmware) -> None:
    done = cosim_run(str(BENCH), "--set", "testbench.duration=30ms", "--out", str(tmp_path),
                     "--json")
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    assert summary["passed"] is True and summary["failed"] == []
    assert summary["metrics"]["default"]["control_period"] == pytest.approx(1e-4)
    assert "settling_time" in done.stdout and "PASS" in done.stdout
    for name in ("metrics.json", "step_response.png", "default/trace.npz",
                 "default/trace.vcd"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert (tmp_path / "default" / "console.txt").exists()
    written = json.loads((tmp_path / "metrics.json").read_text())
    assert written["metrics"] == summary["metrics"]


def test_a_failed_assertion_exits_1_and_names_it(tmp_path: Path, firmware: Firmware) -> None:
    done = cosim_run(str(BENCH), "--set", "testbench.duration=5ms", "--set",
                     'assert=[{metric="settling_time", max="1 ms"}]', "--out", str(tmp_path))
    assert done.returncode == 1
    assert "assertion failed: settling_time <= 0.001 (default)" in done.stderr


@pytest.mark.parametrize(("override", "message"), [
    ("testbench.firmware=examples/absent", "[testbench] firmware: firmware/Makefile builds "
                                           "no program 'examples/absent'"),
    ("plant.parameters.mass_kg=1", "[plant.parameters] mass_kg: RlcLowPass has no parameter"),
    ("testbench.colour=1", "[testbench] colour: unknown key"),
    ('plant.parameters.inductance_H="2 s"', "[plant.parameters] inductance_H: '2 s' is in s"),
    ('wiring={"DAC0.out"="v_typo"}', "[wiring]: RlcLowPass has no input 'v_typo'"),
])
def test_bad_input_exits_2_naming_file_and_key(tmp_path: Path, firmware: Firmware,
                                               override: str, message: str) -> None:
    done = cosim_run(str(BENCH), "--set", override, "--out", str(tmp_path))
    assert done.returncode == 2, done.stdout + done.stderr
    assert f"control_loop_rlc.toml: {message}" in done.stderr


def test_an_unknown_global_is_named(tmp_path: Path, firmware: Firmware) -> None:
    done = cosim_run(str(BENCH), "--set", "globals.no_such_global=1", "--out", str(tmp_path))
    assert done.returncode == 2
    assert "[globals]: control_loop.elf: no global variable 'no_such_global'" in done.stderr
