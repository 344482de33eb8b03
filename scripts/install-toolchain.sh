#!/usr/bin/env bash
# Installs the Debian packages cosim needs when any is missing: the Arm cross compiler with
# newlib (firmware), gdb-multiarch (debugger tests), cmake (Unicorn with cosim's changes,
# scripts/build_unicorn.py) and, with --qemu, the benchmarks' tools: qemu-system-arm (the
# anchor of bench/iss_speed.py) and valgrind (bench/iss_host_instructions.py).
set -euo pipefail
need=()
command -v arm-none-eabi-gcc >/dev/null || need+=(gcc-arm-none-eabi)
[ -f /usr/lib/arm-none-eabi/include/stdlib.h ] || need+=(libnewlib-arm-none-eabi)
command -v gdb-multiarch >/dev/null || need+=(gdb-multiarch)
command -v cmake >/dev/null || need+=(cmake)
if [ "${1:-}" = "--qemu" ]; then
    command -v qemu-system-arm >/dev/null || need+=(qemu-system-arm)
    command -v valgrind >/dev/null || need+=(valgrind)
fi
[ ${#need[@]} -eq 0 ] && exit 0
echo "installing: ${need[*]}"
sudo=""
[ "$(id -u)" -eq 0 ] || sudo="sudo"
$sudo apt-get update -qq
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${need[@]}"
