"""keep_char_array_types: the char array types of code-block sizes outlive collections."""

from __future__ import annotations

import ctypes
import gc

from cosim.iss import unicorn_calls


def test_char_array_types_are_kept_alive_across_collections() -> None:
    unicorn_calls.keep_char_array_types()
    kept = ctypes.c_char * 96
    gc.collect()
    assert (ctypes.c_char * 96) is kept
    assert type(ctypes.create_string_buffer(96)) is kept
    assert len(unicorn_calls._CHAR_ARRAY_TYPES) == unicorn_calls.CHAR_ARRAY_TYPES_KEPT_BYTES // 2
