"""Host instructions per guest instruction, counted by callgrind: where the ISS's time goes.

Wall time on a shared VM moves by ±30 % between processes; an instruction count does not.
Each figure is the difference of two callgrind runs of one process (one ``Cpu.run`` of
the ELF patched to a short and a long iteration count) divided by the difference in
guest instructions, so start-up cancels. Three ways to run the same ELF:

- ``bare``: Unicorn alone, cosim's memory map, no clock (``iss_speed.py``'s ceiling);
- ``hook``: cosim with the C block hook (``COSIM_INLINE_CLOCK=0``);
- ``inline``: cosim with the inline clock (the default on the rebuilt Unicorn).

Takes a few minutes (callgrind runs the code about 50 times slower). Needs valgrind
(``scripts/install-toolchain.sh --qemu`` installs it).

    .venv/bin/python bench/iss_host_instructions.py [--workload compute|alu_bound] [--mode M]
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from elf_patch import patched_copy
from iss_speed import EXAMPLES, ITERATIONS_SYMBOL, run_bare_unicorn, run_cosim, unicorn_build

# (short, long) iteration counts: a few seconds each under callgrind.
WORKLOADS = {"alu_bound": (200, 600), "compute": (2, 6)}
MODES = ("bare", "hook", "inline")
BOARD = "generic-m3"
_COLLECTED = re.compile(r"Collected : (\d+)")


def probe(elf: Path, mode: str) -> None:
    """One run of ``elf`` in ``mode`` (the process callgrind counts)."""
    if mode == "bare":
        run_bare_unicorn(elf, BOARD)
    else:
        run_cosim(elf, BOARD, "native")


def host_instructions(valgrind: str, elf: Path, mode: str) -> int:
    """Host instructions callgrind counted for one probe process."""
    environment = dict(os.environ)
    environment["COSIM_INLINE_CLOCK"] = "0" if mode == "hook" else "1"
    # Idle BLAS threads spin for a while, and callgrind counts their instructions too.
    environment["OPENBLAS_NUM_THREADS"] = "1"
    environment["OMP_NUM_THREADS"] = "1"
    done = subprocess.run(
        [valgrind, "--tool=callgrind", "--smc-check=all-non-file",
         "--callgrind-out-file=/dev/null", sys.executable, __file__, "--probe", str(elf), mode],
        capture_output=True, text=True, check=False, env=environment)
    found = _COLLECTED.search(done.stderr)
    if done.returncode != 0 or found is None:
        raise SystemExit(f"callgrind run failed ({done.returncode}):\n{done.stderr[-2000:]}")
    return int(found.group(1))


def main() -> int:
    """Print host instructions per guest instruction for each workload and mode."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workload", choices=sorted(WORKLOADS), action="append")
    parser.add_argument("--mode", choices=MODES, action="append")
    parser.add_argument("--probe", nargs=2, metavar=("ELF", "MODE"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.probe:
        probe(Path(args.probe[0]), args.probe[1])
        return 0
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        print("valgrind is missing: scripts/install-toolchain.sh --qemu installs it")
        return 2
    print(f"Unicorn: {unicorn_build()}")
    print("host instructions per guest instruction (callgrind, long run minus short run)")
    for name in args.workload or list(WORKLOADS):
        small_n, large_n = WORKLOADS[name]
        with tempfile.TemporaryDirectory() as scratch:
            folder = Path(scratch)
            elf = EXAMPLES / f"{name}.elf"
            small = patched_copy(elf, ITERATIONS_SYMBOL, small_n, folder)
            large = patched_copy(elf, ITERATIONS_SYMBOL, large_n, folder)
            guest = run_cosim(large, BOARD, "native")[1] - run_cosim(small, BOARD, "native")[1]
            figures = []
            for mode in args.mode or MODES:
                host = host_instructions(valgrind, large, mode) - host_instructions(
                    valgrind, small, mode)
                figures.append(f"{mode} {host / guest:6.2f}")
            print(f"  {name:10s} ({guest} guest instructions): " + "   ".join(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
