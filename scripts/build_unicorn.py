"""Build Unicorn with cosim's changes (scripts/unicorn_patch.py) and install it into the
running interpreter's environment in place of the stock wheel of the same version.

Steps: download the source release of the installed Unicorn version from the package
index, unpack it under build/unicorn, apply the changes, build the Arm-only library with
CMake, and install the Python package with that library as its prebuilt one. Does nothing
when the installed library already carries this patch level. Takes about a minute on two
cores.

    .venv/bin/python scripts/build_unicorn.py

Set ``COSIM_STOCK_UNICORN=1`` to skip it and keep the stock wheel (every result is the
same; load/store-heavy firmware runs slower).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tarfile
from importlib import metadata
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from unicorn_patch import PATCH_LEVEL, apply

ROOT = Path(__file__).resolve().parent.parent
WORK = ROOT / "build" / "unicorn"
LIBRARY = "libunicorn.so.2"


def installed_patch_level() -> int:
    """The patch level of the Unicorn library a fresh interpreter loads (0: stock)."""
    probe = ("from unicorn.unicorn_py3.unicorn import uclib; "
             "f = getattr(uclib, 'uc_cosim_patch_level', None); print(f() if f else 0)")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          check=True, env={k: v for k, v in os.environ.items()
                                           if k != "LIBUNICORN_PATH"})
    return int(done.stdout.strip())


def run(*command: str | Path) -> None:
    """Run a build step quietly; on failure print its output's tail and stop."""
    line = " ".join(str(part) for part in command)
    print("  " + line, flush=True)
    done = subprocess.run([str(part) for part in command], capture_output=True, text=True,
                          check=False)
    if done.returncode != 0:
        print((done.stdout + done.stderr)[-4000:], file=sys.stderr)
        raise SystemExit(f"failed ({done.returncode}): {line}\n"
                         "set COSIM_STOCK_UNICORN=1 to keep the stock Unicorn wheel instead")


def main() -> int:
    """Build and install unless already done; 0 on success."""
    if os.environ.get("COSIM_STOCK_UNICORN") == "1":
        print("COSIM_STOCK_UNICORN=1: keeping the stock Unicorn wheel")
        return 0
    if installed_patch_level() == PATCH_LEVEL:
        return 0
    if shutil.which("cmake") is None:
        raise SystemExit("cmake is needed to build Unicorn (scripts/install-toolchain.sh "
                         "installs it), or set COSIM_STOCK_UNICORN=1")
    version = metadata.version("unicorn")
    print(f"building Unicorn {version} with cosim's changes (patch level {PATCH_LEVEL})")
    shutil.rmtree(WORK, ignore_errors=True)
    WORK.mkdir(parents=True)
    run(sys.executable, "-m", "pip", "download", "-q", "--no-binary", ":all:", "--no-deps",
        "-d", WORK, f"unicorn=={version}")
    (archive,) = WORK.glob(f"unicorn-{version}.tar.gz")
    with tarfile.open(archive) as tar:
        tar.extractall(WORK, filter="data")
    package = WORK / f"unicorn-{version}"
    apply(package / "src")
    library_build = WORK / "library"
    run("cmake", "-S", package / "src", "-B", library_build, "-DCMAKE_BUILD_TYPE=Release",
        "-DUNICORN_BUILD_TESTS=off")
    run("cmake", "--build", library_build, f"-j{os.cpu_count() or 2}")
    # The package's setup.py installs a library found in prebuilt/ instead of building.
    shutil.copy(library_build / LIBRARY, package / "prebuilt" / LIBRARY)
    run(sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--force-reinstall", package)
    level = installed_patch_level()
    if level != PATCH_LEVEL:
        raise SystemExit(f"the installed Unicorn reports patch level {level}, "
                         f"not {PATCH_LEVEL}")
    print(f"Unicorn {version} with cosim's changes installed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
