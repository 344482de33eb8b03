"""Unicorn callbacks registered with libunicorn directly, without the binding's wrappers.

The binding calls each Python callback through two wrapper frames that pack ``*args``
and ``**kwargs`` (its exception guard and its per-hook-type adapter). The peripheral
accesses and the exception return come several times per interrupt, so these
callbacks go to ctypes function pointers of their own, with the same guard: the first
exception a callback raises is kept, the emulation stops, and :meth:`raise_error` (called
after every ``emu_start``) raises it as the binding would.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from typing import Any

from unicorn import UC_HOOK_INTR, UcError
from unicorn.unicorn_py3.unicorn import uclib

from cosim.iss.unicorn_calls import engine_handle, hook_add_on_every_address

MmioRead = Callable[[int, int, int], int]  # (offset, size_bytes, user) -> value
MmioWrite = Callable[[int, int, int, int], None]  # (offset, size_bytes, value, user)
InterruptHook = Callable[[int], None]  # (interrupt number)
# (C read function, C write function, their region record with py_read and py_write)
NativeMmio = tuple[ctypes.c_void_p, ctypes.c_void_p, Any]
# A page's native callbacks, if a fast path serves it (cosim.sync.fastio: Cpu.attach)
NativePages = Callable[[int], NativeMmio | None]


def native_mmio(read: Any, write: Any, record: Any) -> NativeMmio:
    """What Cpu.attach maps a page with: a native library's MMIO ``read`` and ``write``
    functions, as addresses, and the ``record`` Unicorn passes them."""
    return ctypes.cast(read, ctypes.c_void_p), ctypes.cast(write, ctypes.c_void_p), record

# uint64_t (*)(uc_engine *, uint64_t offset, unsigned size, void *user) and its write
# twin; ``user`` travels in the Python closure instead, so libunicorn gets NULL.
_MMIO_READ = ctypes.CFUNCTYPE(ctypes.c_uint64, ctypes.c_void_p, ctypes.c_uint64,
                              ctypes.c_uint, ctypes.c_void_p)
_MMIO_WRITE = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_uint64, ctypes.c_uint,
                               ctypes.c_uint64, ctypes.c_void_p)
_HOOK_INTR = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_uint32, ctypes.c_void_p)


class RawCallbacks:
    """The directly registered callbacks of one Unicorn engine, and their first error."""

    def __init__(self, uc: Any) -> None:
        self._uc = uc
        self._handle = engine_handle(uc)
        self._kept: list[Any] = []  # libunicorn holds only the C pointers
        self.error: BaseException | None = None
        self._interrupt: InterruptHook = lambda _number: None
        self._native: Any = None  # the native interrupt hook's Python side (a FastReturn)

    def _fail(self, error: BaseException) -> None:
        if self.error is None:
            self.error = error
        self._uc.emu_stop()

    def fail(self, error: BaseException) -> None:
        """Keep ``error`` (the first one) and stop: for a native path's own Python
        callback, which must not raise through C; :meth:`raise_error` raises it."""
        self._fail(error)

    def map_mmio(self, address: int, size_bytes: int, read: MmioRead, write: MmioWrite,
                 user: int, native: NativeMmio | None = None) -> None:
        """Map ``size_bytes`` at ``address`` as MMIO served by ``read`` and ``write``.

        With ``native`` (C read and write functions and their region record), Unicorn
        calls those instead; they serve what they can and pass the rest on to ``read``
        and ``write`` through the record's ``py_read`` and ``py_write``."""
        fail = self._fail

        def on_read(_uc: object, offset: int, size: int, _user: object) -> int:
            try:
                return read(offset, size, user)
            except BaseException as error:  # raised again after emu_start
                fail(error)
                return 0

        def on_write(_uc: object, offset: int, size: int, value: int, _user: object) -> None:
            try:
                write(offset, size, value, user)
            except BaseException as error:  # raised again after emu_start
                fail(error)

        read_pointer, write_pointer = _MMIO_READ(on_read), _MMIO_WRITE(on_write)
        read_address = ctypes.cast(read_pointer, ctypes.c_void_p)
        write_address = ctypes.cast(write_pointer, ctypes.c_void_p)
        user_data: ctypes.c_void_p | None = None
        if native is not None:
            native_read, native_write, region = native
            region.py_read, region.py_write = read_address.value, write_address.value
            read_address, write_address = native_read, native_write
            user_data = ctypes.c_void_p(ctypes.addressof(region))
            self._kept.append(region)
        status = uclib.uc_mmio_map(self._handle, address, size_bytes, read_address, user_data,
                                   write_address, user_data)
        if status != 0:
            raise UcError(status)
        self._kept += [read_pointer, write_pointer]

    def add_interrupt_hook(self, hook: InterruptHook, native: Any = None) -> None:
        """Call ``hook(number)`` at every interrupt Unicorn raises (SVC, BKPT, EXC_RETURN).

        With ``native`` (a FastReturn: its C ``hook`` and its ``state`` record), Unicorn
        calls the C hook, which serves what it can and calls back for the rest; the
        record's own Python hook then calls :meth:`guarded_interrupt`."""
        self._interrupt = hook
        if native is not None:
            status, _handle = hook_add_on_every_address(
                self._uc, UC_HOOK_INTR, native.hook,
                ctypes.c_void_p(ctypes.addressof(native.state)))
            if status != 0:
                raise UcError(status)
            self._native = native
            return

        def on_interrupt(_uc: object, number: int, _user: object) -> None:
            self.guarded_interrupt(number)

        pointer = _HOOK_INTR(on_interrupt)
        status, _handle = hook_add_on_every_address(self._uc, UC_HOOK_INTR, pointer, None)
        if status != 0:
            raise UcError(status)
        self._kept.append(pointer)

    def guarded_interrupt(self, number: int) -> None:
        """The interrupt hook, with the callbacks' guard: an exception is kept and stops."""
        try:
            self._interrupt(number)
        except BaseException as error:  # raised again after emu_start
            self._fail(error)

    def prepare_native(self, exact: bool) -> None:
        """Before a run (``exact``: it must end at a planned address or count): tell the
        native interrupt hook what it may do."""
        if self._native is not None:
            self._native.prepare(exact)

    def flush_native(self) -> None:
        """After a run: apply what the native interrupt hook did."""
        if self._native is not None:
            self._native.flush()

    def raise_error(self) -> None:
        """Apply what the native interrupt hook did, then raise (and forget) the first
        exception a callback raised since the last call."""
        if self._native is not None:
            self._native.flush()
        error = self.error
        if error is not None:
            self.error = None
            raise error
