"""Host instructions of one testbench run, counted by callgrind: a speed figure that does
not move with the load of a shared machine.

Callgrind counts only inside the run itself (the part ``run_variant`` times as
``wall_s``: from the first instruction to the last, the set-up and the metrics left out),
of a warm run: the testbench runs once first in the same process. The count is switched
on and off around the run by callgrind's client requests, from a small C helper built
here with the system's C compiler and valgrind's header. Takes about a minute and a half
a testbench (callgrind runs Python about 50 times slower). Needs valgrind
(``scripts/install-toolchain.sh --qemu`` installs it).

    .venv/bin/python bench/run_host_instructions.py [TESTBENCH.toml ...]

Without arguments: the disk drive's long seek and the Arduino stepper.
"""

from __future__ import annotations

import argparse
import ctypes
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

DEFAULT_TESTBENCHES = ("testbenches/disk_seek_long.toml", "testbenches/stepper.toml")
_TOGGLE_SOURCE = """
#include <valgrind/callgrind.h>
void cosim_toggle_collect(void) { CALLGRIND_TOGGLE_COLLECT; }
"""
_COLLECTED = re.compile(r"Collected : (\d+)")


def build_toggle(folder: Path) -> Path:
    """The shared library whose one function switches callgrind's counting on or off."""
    source, library = folder / "toggle.c", folder / "libtoggle.so"
    source.write_text(_TOGGLE_SOURCE)
    subprocess.run(["cc", "-O2", "-shared", "-fPIC", "-o", str(library), str(source)],
                   check=True)
    return library


def probe(testbench: Path, toggle_library: Path) -> None:
    """In the process callgrind runs: a warm-up run, then the run that is counted."""
    from cosim.testbench import load_testbench, run_variant
    from cosim.testbench import runner as testbench_runner
    from cosim.testbench.assembly import build_firmware, resolve_board

    toggle = ctypes.CDLL(str(toggle_library)).cosim_toggle_collect
    bench = load_testbench(testbench, [])
    build_firmware(bench, resolve_board(bench))
    run_variant(bench)
    plain_driver = testbench_runner.run_in_slices(None, bench.variant)

    def counted(sim: object, end_cycles: int) -> object:
        toggle()
        try:
            return plain_driver(sim, end_cycles)  # type: ignore[arg-type]
        finally:
            toggle()

    record = run_variant(bench, driver=counted)  # type: ignore[arg-type]
    print(f"simulated_s={record.simulation.time_s!r}")


def count(testbench: Path, toggle_library: Path) -> tuple[int, float]:
    """(host instructions of the run, simulated seconds)."""
    with tempfile.TemporaryDirectory() as folder:
        done = subprocess.run(
            ["valgrind", "--tool=callgrind", "--collect-atstart=no",
             f"--callgrind-out-file={folder}/callgrind.out", sys.executable, __file__,
             "--probe", str(testbench), "--toggle", str(toggle_library)],
            capture_output=True, text=True, check=False, cwd=ROOT)
    collected = _COLLECTED.search(done.stderr)
    simulated = re.search(r"simulated_s=([0-9.e+-]+)", done.stdout)
    if done.returncode != 0 or collected is None or simulated is None:
        raise RuntimeError(f"callgrind run of {testbench} failed:\n{done.stderr[-2000:]}")
    return int(collected.group(1)), float(simulated.group(1))


def main() -> int:
    """Count each testbench's run and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("testbenches", nargs="*", default=list(DEFAULT_TESTBENCHES))
    parser.add_argument("--probe", help=argparse.SUPPRESS)
    parser.add_argument("--toggle", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.probe:
        probe(Path(args.probe), Path(args.toggle))
        return 0
    if shutil.which("valgrind") is None:
        print("valgrind is not installed (scripts/install-toolchain.sh --qemu installs it)")
        return 1
    print(f"{'testbench':<34} {'simulated':>10} {'host instructions':>18} {'per sim. ms':>12}")
    with tempfile.TemporaryDirectory() as folder:
        toggle = build_toggle(Path(folder))
        for name in args.testbenches:
            instructions, simulated_s = count(ROOT / name, toggle)
            print(f"{name:<34} {simulated_s * 1e3:8.1f}ms {instructions / 1e6:16.1f} M "
                  f"{instructions / (simulated_s * 1e3) / 1e6:10.2f} M")
    return 0


if __name__ == "__main__":
    sys.exit(main())
