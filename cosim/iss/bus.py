"""The memory-mapped I/O bus: devices claim address ranges, the CPU dispatches to them.

Unicorn maps MMIO in whole pages, so the bus maps each 4 KiB page once and decodes
addresses within it; several small devices can share a page.
"""

from __future__ import annotations

from typing import Protocol

PAGE_BYTES = 0x1000


class MmioDevice(Protocol):
    """What the bus needs from a device. Addresses are absolute; times are CPU cycles."""

    name: str

    def regions(self) -> list[tuple[int, int]]:
        """``(base, size_bytes)`` ranges the device occupies."""
        ...

    def decodes(self, address: int) -> bool:
        """True when a register lives at ``address`` (fixed once attached: the bus caches
        the answer)."""
        ...

    def is_timed(self, address: int, is_write: bool) -> bool:
        """True when the access needs the exact instant (stop-and-replay); fixed once
        attached, like ``decodes`` (the CPU's MMIO path keeps the answer per address)."""
        ...

    def read(self, address: int, size_bytes: int, now_cycles: int) -> int:
        """A software read."""
        ...

    def write(self, address: int, size_bytes: int, value: int, now_cycles: int) -> None:
        """A software write."""
        ...

    def peek(self, address: int, now_cycles: int) -> int:
        """The 32-bit register at ``address`` without read side effects (for debuggers)."""
        ...

    def dump(self, now_cycles: int) -> list[tuple[str, int, int]]:
        """``(register, address, value)`` of every readable register, read by ``peek``."""
        ...

    def reset(self) -> None:
        """Return to reset state."""
        ...


class PeripheralBus:
    """Devices by page, for decoding MMIO accesses."""

    def __init__(self) -> None:
        self._by_page: dict[int, list[MmioDevice]] = {}
        # device_at's answers by address: every MMIO access asks, for a handful of addresses.
        self._by_address: dict[int, MmioDevice | None] = {}
        self.devices: list[MmioDevice] = []

    def attach(self, device: MmioDevice) -> list[int]:
        """Add ``device``; returns the pages that were not mapped before."""
        new_pages = []
        for base, size in device.regions():
            first = base & ~(PAGE_BYTES - 1)
            for page in range(first, base + size, PAGE_BYTES):
                if page not in self._by_page:
                    self._by_page[page] = []
                    new_pages.append(page)
                if device not in self._by_page[page]:
                    self._by_page[page].append(device)
        self.devices.append(device)
        self._by_address.clear()
        return new_pages

    def device_at(self, address: int) -> MmioDevice | None:
        """The device decoding ``address``, or None."""
        try:
            return self._by_address[address]
        except KeyError:
            pass
        found = next((device for device in self._by_page.get(address & ~(PAGE_BYTES - 1), ())
                      if device.decodes(address)), None)
        self._by_address[address] = found
        return found

    def device(self, name: str) -> MmioDevice:
        """A device by name; KeyError lists the known names."""
        for device in self.devices:
            if device.name == name:
                return device
        known = ", ".join(d.name for d in self.devices)
        raise KeyError(f"no device {name!r} on the bus (known: {known})")
