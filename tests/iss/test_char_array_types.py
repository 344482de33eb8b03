"""keep_char_array_types: the char array types of code-block sizes outlive collections
(ctypes itself keeps array types only weakly, so each read of a new block would build
its buffer's type again)."""

from __future__ import annotations

import ctypes
import gc
import weakref

from cosim.iss import unicorn_calls


def test_char_array_types_are_kept_alive_across_collections() -> None:
    unicorn_calls.keep_char_array_types()
    kept = weakref.ref(ctypes.c_char * 96)
    gc.collect()
    assert kept() is not None
    assert type(ctypes.create_string_buffer(96)) is kept()
    assert len(unicorn_calls._CHAR_ARRAY_TYPES) == unicorn_calls.CHAR_ARRAY_TYPES_KEPT_BYTES // 2


def test_an_unkept_size_is_collected() -> None:
    # What the keeping is for: without it, the type goes with the last buffer.
    unkept = weakref.ref(ctypes.c_char * (unicorn_calls.CHAR_ARRAY_TYPES_KEPT_BYTES + 1))
    gc.collect()
    assert unkept() is None
