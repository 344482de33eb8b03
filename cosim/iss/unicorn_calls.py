"""Calls into libunicorn for the hot paths, without the binding's per-call conversions,
and the loading of cosim's own native helpers that call it from C.

The Python binding declares ``argtypes`` on its ``uclib`` functions, so every call
converts each argument again; its ``mem_read``/``reg_read`` also build new objects per
call. A prototype that declares only the return type, called with arguments that are
already ctypes objects (arrays, buffers, the engine handle) or small ints, passes them
as they are: a one-register read costs about 0.6 µs instead of 1.3 µs.
"""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path
from typing import Any

from unicorn.unicorn_py3.unicorn import uclib

_RETURNS_STATUS = ctypes.CFUNCTYPE(ctypes.c_int)
# ctypes keeps its array types (``c_char * n``, which ``create_string_buffer`` and the
# binding's ``mem_read`` make for every read) only as weak references, and a type lives
# until the cyclic collector frees it: a run reading each new block's code (the cost
# model, the access locator) then built a type per read, some 20 µs each.
_CHAR_ARRAY_TYPES: list[type] = []
CHAR_ARRAY_TYPES_KEPT_BYTES = 512


def keep_char_array_types() -> None:
    """Keep ``c_char * n`` alive for every even n up to CHAR_ARRAY_TYPES_KEPT_BYTES (the
    sizes of Thumb code blocks), once per process (about 8 ms)."""
    if not _CHAR_ARRAY_TYPES:
        _CHAR_ARRAY_TYPES.extend(ctypes.c_char * n
                                 for n in range(2, CHAR_ARRAY_TYPES_KEPT_BYTES + 1, 2))


def address_of(function: Any) -> int:
    """The C address of a libunicorn function (from ``uclib``), for native helpers."""
    address = ctypes.cast(function, ctypes.c_void_p).value
    if address is None:
        raise RuntimeError(f"libunicorn function {function!r} has no address")
    return address


def bare(function: Any) -> Any:
    """A libunicorn function (from ``uclib``) callable without argument conversion.

    Every argument must be a ctypes object or an int that fits a C ``int``.
    """
    return _RETURNS_STATUS(address_of(function))


def bare_function(function: Any) -> Any:
    """A ctypes library function (``status f(...)``) callable without argument
    conversion, under the rules of :func:`bare`; ints up to 2**32 - 1 pass as 32 bits."""
    address = ctypes.cast(function, ctypes.c_void_p).value
    if address is None:
        raise RuntimeError(f"native function {function!r} has no address")
    return _RETURNS_STATUS(address)


def unicorn_patch_level() -> int:
    """Which of cosim's changes to Unicorn the loaded library carries (0: the stock wheel).

    ``make setup`` rebuilds Unicorn with them (scripts/unicorn_patch.py): no exit check
    after each RAM load and store, one inline check per block, and the inline cycle
    clock (level 2 and up). Results are identical either way; firmware runs faster with
    them.
    """
    level = getattr(uclib, "uc_cosim_patch_level", None)
    return int(level()) if level is not None else 0


def engine_handle(uc: Any) -> ctypes.c_void_p:
    """The ``uc_engine *`` behind a Python ``Uc``, as a ctypes pointer argument."""
    handle = uc._uch
    return handle if isinstance(handle, ctypes.c_void_p) else ctypes.c_void_p(handle)


# uc_err uc_reg_{read,write}_batch(uc_engine *uc, int *regs, void **vals, int count)
REG_READ_BATCH = bare(uclib.uc_reg_read_batch)
REG_WRITE_BATCH = bare(uclib.uc_reg_write_batch)
# uc_err uc_mem_{read,write}(uc_engine *uc, uint64_t address, void *bytes, uint64_t size):
# the 64-bit arguments go as ctypes.c_uint64.
MEM_READ = bare(uclib.uc_mem_read)
MEM_WRITE = bare(uclib.uc_mem_write)


def hook_add_on_every_address(uc: Any, hook_type: int, function: Any,
                              user_data: ctypes.c_void_p | None) -> tuple[int, ctypes.c_size_t]:
    """``uc_hook_add`` of C function pointer ``function`` as a ``hook_type`` hook on every
    address (begin 1 > end 0), passing ``user_data``: (Unicorn's status, the handle)."""
    handle = ctypes.c_size_t()
    status = uclib.uc_hook_add(engine_handle(uc), ctypes.byref(handle), hook_type,
                               ctypes.cast(function, ctypes.c_void_p), user_data,
                               ctypes.c_uint64(1), ctypes.c_uint64(0))
    return status, handle


def add_native_hook(uc: Any, hook_type: int, function: Any, user_data: ctypes.Structure,
                    what: str) -> ctypes.c_size_t:
    """Register C ``function`` (a native helper's) as a ``hook_type`` hook on every address,
    passing it a pointer to ``user_data``; the caller keeps ``user_data`` alive. Returns
    the hook handle; RuntimeError names ``what`` when Unicorn refuses."""
    status, handle = hook_add_on_every_address(
        uc, hook_type, function, ctypes.c_void_p(ctypes.addressof(user_data)))
    if status != 0:
        raise RuntimeError(f"uc_hook_add for the native {what} failed with {status}")
    return handle


@functools.cache
def native_helper(folder: Path, stem: str) -> ctypes.CDLL | None:
    """The native helper library ``stem`` the package build compiled into ``folder``
    (``_cycleclock``, ``_tlbfill``, ``_frames``), or None when it was not built. Loaded
    once per process: every CPU asks for all three."""
    for candidate in sorted(folder.glob(f"{stem}*.so")):
        try:
            return ctypes.CDLL(str(candidate))
        except OSError:
            continue
    return None


def check_layouts(library: ctypes.CDLL, source: str,
                  layouts: dict[str, type[ctypes.Structure]]) -> None:
    """Raise RuntimeError unless each sizeof function of ``library`` named in ``layouts``
    (returning bytes, as uint64) gives the size of the ctypes mirror beside it: C file
    ``source`` and Python would otherwise read each other's fields wrongly."""
    for name, structure in layouts.items():
        function = getattr(library, name)
        function.restype = ctypes.c_uint64
        if function() != ctypes.sizeof(structure):
            raise RuntimeError(f"{source} and {structure.__name__} disagree on the layout")
