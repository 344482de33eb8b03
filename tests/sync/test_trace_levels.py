"""A digital channel's ``record_levels`` stores what a ``record`` call per level stores
(the native exception log's entries and returns go in with it), and refuses what
``record`` refuses."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from cosim.sync.trace import DIGITAL_X, ChannelSpec, SignalKind, Trace


def _channel(trace: Trace, name: str, first: tuple[int, int] | None) -> Any:
    channel = trace.channel(ChannelSpec(name, SignalKind.DIGITAL))
    if first is not None:
        channel.record(*first)
    return channel


@pytest.mark.parametrize(("first", "ticks", "levels"), [
    ((0, 0), [10, 20, 30, 40], [1, 0, 1, 0]),            # a periodic interrupt
    ((0, 0), [10, 20, 30], [1, 0, 1]),
    ((0, 0), [10], [1]),
    ((0, 1), [10, 20], [1, 0]),                          # the first repeats the last
    ((0, 0), [10, 10, 10, 10], [1, 0, 1, 0]),            # at one tick
    ((0, 0), [10, 20, 30, 40], [1, 1, 0, 0]),            # repeats inside
    ((0, 0), [10, 20, 30], [DIGITAL_X, 1, DIGITAL_X]),
    (None, [0, 5], [1, 0]),                              # nothing recorded before
    ((0, 0), [], []),
])
def test_record_levels_stores_what_a_record_per_level_stores(
        first: tuple[int, int] | None, ticks: list[int], levels: list[int]) -> None:
    trace = Trace(1000)
    at_once, one_by_one = _channel(trace, "a", first), _channel(trace, "b", first)
    at_once.record_levels(ticks, levels)
    for tick, level in zip(ticks, levels, strict=True):
        one_by_one.record(tick, level)
    assert np.array_equal(at_once.ticks(), one_by_one.ticks())
    assert np.array_equal(at_once.values(), one_by_one.values())
    # and both go on alike
    at_once.record(50, 1)
    one_by_one.record(50, 1)
    assert np.array_equal(at_once.values(), one_by_one.values())


@pytest.mark.parametrize(("ticks", "levels", "error"), [
    ([10, 5], [1, 0], ValueError),        # a tick before the last
    ([3, 20], [1, 0], ValueError),        # before the channel's last tick (5)
    ([10, 20], [1, 2], ValueError),       # not a level
    ([10, 20], [1.5, 0], ValueError),
    ([10.0, 20], [1, 0], TypeError),      # a tick that is not an int
    ([10, 20], [1], ValueError),          # counts differ
])
def test_record_levels_refuses_what_record_refuses(
        ticks: list[Any], levels: list[Any], error: type[Exception]) -> None:
    channel = _channel(Trace(1000), "a", (5, 0))
    with pytest.raises(error):
        channel.record_levels(ticks, levels)
