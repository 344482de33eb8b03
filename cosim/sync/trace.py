"""Recorded signals of a co-simulation run, in integer ticks of the simulation clock.

A signal costs nothing until someone creates its channel: producers call
``channel.record(tick, value)`` only on channels that exist, so there is no global hook.
Storage is one ``array('q')`` of ticks and one ``array('q')``/``array('d')`` of values per
channel; both grow geometrically, so a record call is amortised O(1) and holds 8 + 8 bytes.

Digital levels are 0, 1 or ``DIGITAL_X`` (-1, unknown). Integer channels take values in
``[-2**(width-1), 2**width - 1]`` so that both signed and unsigned views of a register fit; a
64-bit value above ``2**63 - 1`` is stored as its two's-complement int64.
"""

from __future__ import annotations

import enum
import itertools
import json
import operator
import os
import re
import zipfile
from array import array
from bisect import bisect_right
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

DIGITAL_X = -1
"""The stored level of a digital signal whose value is unknown ('x' in a VCD)."""

_DIGITAL_LEVELS = frozenset((0, 1, DIGITAL_X))
_INT64_MAX = (1 << 63) - 1
_NAME = re.compile(r"^[A-Za-z0-9_]+(\.[A-Za-z0-9_]+)*$")
# A fixed date makes the .npz byte-identical from run to run (zip stores a timestamp per entry).
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
_NPZ_CHANNELS_KEY = "channels"


class SignalKind(enum.Enum):
    """What a channel holds: a float, one bit, or an integer of ``width_bits`` bits."""

    REAL = "real"
    DIGITAL = "digital"
    INTEGER = "integer"


@dataclass(frozen=True)
class ChannelSpec:
    """A channel's identity: dotted hierarchical name, kind, unit (e.g. "V"), width in bits."""

    name: str
    kind: SignalKind
    unit: str = ""
    width_bits: int = 1
    description: str = ""

    def __post_init__(self) -> None:
        if not _NAME.match(self.name):
            raise ValueError(
                f"channel name {self.name!r}: use dot-separated parts of letters, digits and _"
            )
        if self.kind is SignalKind.DIGITAL and self.width_bits != 1:
            raise ValueError(f"channel {self.name!r}: a digital signal is 1 bit wide")
        if self.kind is SignalKind.INTEGER and not 1 <= self.width_bits <= 64:
            raise ValueError(f"channel {self.name!r}: width_bits must be 1..64")


class Channel:
    """The samples of one signal: ticks non-decreasing, values as recorded.

    ``Channel(spec)`` gives the subclass for ``spec.kind``, each with its own ``record`` so
    the hot path tests nothing about the kind. DIGITAL and INTEGER channels keep only changes
    (a repeated value is dropped); REAL channels keep every sample, because a sampled analog
    value is data even when it repeats.
    """

    __slots__ = ("_last_tick", "_last_value", "_ticks", "_values", "spec")

    def __new__(cls, spec: ChannelSpec) -> Channel:
        if cls is Channel:
            cls = _CHANNEL_CLASSES[spec.kind]
        return super().__new__(cls)

    def __init__(self, spec: ChannelSpec) -> None:
        self.spec = spec
        self._ticks = array("q")
        # Any: "d" holds floats, "q" ints; the subclass's record decides which values arrive.
        self._values: array[Any] = array("d" if spec.kind is SignalKind.REAL else "q")
        self._last_tick = 0  # also rejects negative ticks on the first record
        self._last_value: float | int | None = None  # None differs from every first value

    def record(self, tick: int, value: float | int) -> None:
        """Append ``value`` at ``tick`` (simulation ticks, >= 0, never decreasing)."""
        raise NotImplementedError

    def record_held(self, ticks: range, value: float | int) -> None:
        """``value`` at every tick of ``ticks`` (increasing), exactly as a ``record`` call
        per tick would store it."""
        for tick in ticks:
            self.record(tick, value)

    def record_levels(self, ticks: Sequence[int], values: Sequence[float | int]) -> None:
        """``record(ticks[k], values[k])`` for every k, in order (an exception's entries
        and returns from a native log)."""
        for tick, value in zip(ticks, values, strict=True):
            self.record(tick, value)

    def _reject_tick(self, tick: int) -> None:
        raise ValueError(
            f"channel {self.spec.name!r}: tick {tick} is before tick {self._last_tick}; "
            "ticks must be >= 0 and non-decreasing"
        )

    def _reject_tick_type(self, tick: object) -> None:
        raise TypeError(f"channel {self.spec.name!r}: tick must be an int, not {tick!r}")

    def __len__(self) -> int:
        return len(self._ticks)

    def __repr__(self) -> str:
        return f"Channel({self.spec.name!r}, {self.spec.kind.value}, {len(self)} samples)"

    def ticks(self) -> np.ndarray:
        """A copy of the sample ticks (int64)."""
        # Copy: a view would pin the array's buffer and make the next append fail.
        return np.frombuffer(self._ticks, dtype=np.int64).copy()

    def values(self) -> np.ndarray:
        """A copy of the sample values: float64 for REAL, int64 otherwise."""
        dtype = np.float64 if self.spec.kind is SignalKind.REAL else np.int64
        return np.frombuffer(self._values, dtype=dtype).copy()

    def value_at(self, tick: int) -> float | int:
        """Zero-order hold: the last value recorded at or before ``tick``."""
        index = bisect_right(self._ticks, tick) - 1
        if index < 0:
            first = f"first sample at tick {self._ticks[0]}" if self._ticks else "no samples"
            raise ValueError(f"channel {self.spec.name!r}: no value at tick {tick} ({first})")
        return self._values[index]

    def clear(self) -> None:
        """Drop every sample (the time base restarted)."""
        self._load(np.zeros(0, dtype=np.int64), np.zeros(0))

    def _load(self, ticks: np.ndarray, values: np.ndarray) -> None:
        """Replace the samples with saved arrays, bit for bit."""
        self._ticks = array("q", np.ascontiguousarray(ticks, dtype=np.int64).tobytes())
        code = self._values.typecode
        dtype = np.float64 if code == "d" else np.int64
        self._values = array(code)
        self._values.frombytes(np.ascontiguousarray(values, dtype=dtype).tobytes())
        if len(self._ticks) != len(self._values):
            raise ValueError(f"channel {self.spec.name!r}: tick and value counts differ")
        self._last_tick = self._ticks[-1] if self._ticks else 0
        self._last_value = self._values[-1] if self._values else None


class _RealChannel(Channel):
    __slots__ = ()

    def record(self, tick: int, value: float | int) -> None:
        """Append ``value`` at ``tick`` (simulation ticks, >= 0, never decreasing)."""
        if tick < self._last_tick:
            self._reject_tick(tick)
        self._values.append(value)
        try:
            self._ticks.append(tick)
        except TypeError:
            self._values.pop()
            self._reject_tick_type(tick)
        self._last_tick = tick


class _ChangesChannel(Channel):
    """A channel that keeps changes only: a held value needs its first and last tick."""

    __slots__ = ()

    def record_held(self, ticks: range, value: float | int) -> None:
        """``value`` at every tick of ``ticks`` (increasing): a repeat stores nothing."""
        if len(ticks):
            self.record(ticks[0], value)
            self.record(ticks[-1], value)


class _DigitalChannel(_ChangesChannel):
    __slots__ = ()

    def record(self, tick: int, value: float | int) -> None:
        """Record level 0, 1 or DIGITAL_X at ``tick`` when it differs from the last one."""
        if tick < self._last_tick:
            self._reject_tick(tick)
        if value == self._last_value:
            self._last_tick = tick
            return
        if value not in _DIGITAL_LEVELS:
            raise ValueError(
                f"channel {self.spec.name!r}: digital level must be 0, 1 or DIGITAL_X, "
                f"not {value!r}"
            )
        self._values.append(value)  # inlined: a helper call costs ~50 ns a record
        try:
            self._ticks.append(tick)
        except TypeError:
            self._values.pop()
            self._reject_tick_type(tick)
        self._last_tick = tick
        self._last_value = value


    def record_levels(self, ticks: Sequence[int], values: Sequence[float | int]) -> None:
        """``record(ticks[k], values[k])`` for every k, in order: at once when the levels
        alternate from a change on (no repeat to drop) and the ticks do not decrease."""
        count = len(ticks)
        if count != len(values):
            raise ValueError(f"{len(values)} values for {count} ticks")
        if count and values[0] != self._last_value and values[0] in _DIGITAL_LEVELS \
                and ticks[0] >= self._last_tick and all(map(operator.le, ticks, ticks[1:])) \
                and (count == 1 or (values[1] != values[0] and values[1] in _DIGITAL_LEVELS
                                    and values[0::2] == [values[0]] * ((count + 1) // 2)
                                    and values[1::2] == [values[1]] * (count // 2))):
            try:  # (ints only, as record's appends take: converted before anything changes)
                new_ticks, new_values = array("q", ticks), array("q", values)
            except TypeError:
                pass
            else:
                self._values.extend(new_values)
                self._ticks.extend(new_ticks)
                self._last_tick = ticks[-1]
                self._last_value = values[-1]
                return
        super().record_levels(ticks, values)


class _IntegerChannel(_ChangesChannel):
    __slots__ = ("_hi", "_lo")

    def __init__(self, spec: ChannelSpec) -> None:
        super().__init__(spec)
        self._lo = -(1 << (spec.width_bits - 1))  # signed and unsigned views both fit
        self._hi = (1 << spec.width_bits) - 1

    def record(self, tick: int, value: float | int) -> None:
        """Record an integer of ``width_bits`` at ``tick`` when it differs from the last one."""
        if tick < self._last_tick:
            self._reject_tick(tick)
        if value == self._last_value:
            self._last_tick = tick
            return
        if not self._lo <= value <= self._hi:
            raise ValueError(
                f"channel {self.spec.name!r}: {value!r} does not fit {self.spec.width_bits} bits"
            )
        self._values.append(value - (1 << 64) if value > _INT64_MAX else value)
        try:
            self._ticks.append(tick)
        except TypeError:
            self._values.pop()
            self._reject_tick_type(tick)
        self._last_tick = tick
        self._last_value = value  # as given, so a repeat of it is still recognised


class RealChannelGroup:
    """REAL channels that record together, one sample each at the same tick (a plant's
    outputs at a synchronisation): one call appends to all of them, exactly as a
    ``record`` call per channel would."""

    __slots__ = ("_channels",)

    def __init__(self, channels: Sequence[Channel]) -> None:
        for channel in channels:
            if not isinstance(channel, _RealChannel):
                raise TypeError(f"{channel!r}: a group holds REAL channels only")
        self._channels = tuple(channels)

    def __len__(self) -> int:
        return len(self._channels)

    def record(self, tick: int, values: Sequence[float]) -> None:
        """Append ``values[i]`` to channel i at ``tick`` (simulation ticks, >= 0, never
        decreasing); ``values`` has one value per channel."""
        if len(values) != len(self._channels):
            raise ValueError(f"{len(values)} values for {len(self._channels)} channels")
        if type(tick) is not int:
            for channel, value in zip(self._channels, values, strict=True):
                channel.record(tick, value)  # which says what is wrong with the tick
            return
        for channel, value in zip(self._channels, values, strict=True):
            if tick < channel._last_tick:
                channel._reject_tick(tick)
            channel._values.append(value)
            channel._ticks.append(tick)
            channel._last_tick = tick

    def record_block(self, ticks: Sequence[int], columns: Sequence[Sequence[float]]) -> None:
        """``record(ticks[k], [column[k] for column in columns])`` for every k, in one call
        per channel (``ticks`` non-decreasing ints; one column per channel)."""
        if len(columns) != len(self._channels):
            raise ValueError(f"{len(columns)} columns for {len(self._channels)} channels")
        if not len(ticks):
            return
        if any(b < a for a, b in itertools.pairwise(ticks)):
            raise ValueError("ticks must be non-decreasing")
        for channel, column in zip(self._channels, columns, strict=True):
            if len(column) != len(ticks):
                raise ValueError(f"{len(column)} values for {len(ticks)} ticks")
            if ticks[0] < channel._last_tick:
                channel._reject_tick(ticks[0])
            channel._values.extend(column)
            channel._ticks.extend(ticks)
            channel._last_tick = ticks[-1]


_CHANNEL_CLASSES: dict[SignalKind, type[Channel]] = {
    SignalKind.REAL: _RealChannel,
    SignalKind.DIGITAL: _DigitalChannel,
    SignalKind.INTEGER: _IntegerChannel,
}


class Trace:
    """All channels of one run; ``tick_hz`` converts ticks to seconds."""

    def __init__(self, tick_hz: int) -> None:
        if tick_hz <= 0:
            raise ValueError(f"tick_hz must be positive, not {tick_hz}")
        self.tick_hz = int(tick_hz)
        self._channels: dict[str, Channel] = {}  # in creation order, which outputs keep
        # Called before anyone reads: producers that log natively record what they hold.
        self._settlers: list[Callable[[], None]] = []

    def add_settler(self, settle: Callable[[], None]) -> None:
        """Call ``settle()`` before every read of the samples (a native path that logs
        samples records them into their channels then)."""
        self._settlers.append(settle)

    def settle(self) -> None:
        """Have every producer record the samples it still holds."""
        for settle in self._settlers:
            settle()

    def channel(self, spec: ChannelSpec) -> Channel:
        """The channel for ``spec``, created on first use; a different spec for a name fails."""
        existing = self._channels.get(spec.name)
        if existing is None:
            existing = self._channels[spec.name] = Channel(spec)
        elif existing.spec != spec:
            raise ValueError(f"channel {spec.name!r} already exists as {existing.spec}, not {spec}")
        return existing

    def get(self, name: str) -> Channel:
        """The channel called ``name``; KeyError lists the known names."""
        self.settle()
        try:
            return self._channels[name]
        except KeyError:
            raise KeyError(f"no channel {name!r}; known: {', '.join(self._channels)}") from None

    def clear(self) -> None:
        """Drop every channel's samples, keeping the channels (after a reset)."""
        for channel in self._channels.values():
            channel.clear()

    def names(self) -> list[str]:
        """Channel names in creation order."""
        return list(self._channels)

    def channels(self) -> list[Channel]:
        """Channels in creation order."""
        self.settle()
        return list(self._channels.values())

    def __contains__(self, name: object) -> bool:
        return name in self._channels

    def seconds(self, ticks: np.ndarray) -> np.ndarray:
        """Ticks converted to seconds (float64; exact below 2**53 ticks, then rounded)."""
        return np.asarray(ticks, dtype=np.float64) / self.tick_hz

    def to_arrays(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Name -> (time in seconds, values) for every channel."""
        self.settle()
        return {
            name: (self.seconds(ch.ticks()), ch.values()) for name, ch in self._channels.items()
        }

    # -- files --------------------------------------------------------------------------

    def write_npz(self, path: str | os.PathLike[str]) -> Path:
        """Arrays ``<name>__tick``, ``<name>__value``, ``tick_hz`` and the specs as JSON."""
        self.settle()
        specs = [{**asdict(ch.spec), "kind": ch.spec.kind.value} for ch in self._channels.values()]
        arrays: dict[str, np.ndarray] = {
            "tick_hz": np.array(self.tick_hz, dtype=np.int64),
            _NPZ_CHANNELS_KEY: np.array(json.dumps(specs, sort_keys=True)),
        }
        for name, ch in self._channels.items():
            arrays[f"{name}__tick"] = ch.ticks()
            arrays[f"{name}__value"] = ch.values()
        out = Path(path)
        # Written by hand rather than np.savez, which stamps every entry with the host's clock.
        with zipfile.ZipFile(out, "w", compression=zipfile.ZIP_STORED) as archive:
            for key, data in arrays.items():
                info = zipfile.ZipInfo(f"{key}.npy", date_time=_ZIP_DATE)
                with archive.open(info, "w", force_zip64=True) as member:
                    np.lib.format.write_array(member, data, allow_pickle=False)
        return out

    @classmethod
    def read_npz(cls, path: str | os.PathLike[str]) -> Trace:
        """A trace saved by ``write_npz``, with identical specs, ticks and value bits."""
        with np.load(Path(path), allow_pickle=False) as data:
            if _NPZ_CHANNELS_KEY not in data:
                raise ValueError(f"{path}: not a cosim trace (no {_NPZ_CHANNELS_KEY!r} entry)")
            trace = cls(int(data["tick_hz"]))
            for entry in json.loads(str(data[_NPZ_CHANNELS_KEY])):
                entry["kind"] = SignalKind(entry["kind"])
                spec = ChannelSpec(**entry)
                trace.channel(spec)._load(data[f"{spec.name}__tick"], data[f"{spec.name}__value"])
        return trace

    def merged_samples(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """All samples in output order: (ticks, channel index, sample index).

        Order is by tick, then channel creation order, then recording order, so files
        written from the same trace are identical.
        """
        self.settle()
        chans = list(self._channels.values())
        counts = [len(ch) for ch in chans]
        ticks = np.concatenate([ch.ticks() for ch in chans] or [np.empty(0, np.int64)])
        chan_idx = np.repeat(np.arange(len(chans), dtype=np.int64), counts)
        sample_idx = np.concatenate(
            [np.arange(n, dtype=np.int64) for n in counts] or [np.empty(0, np.int64)]
        )
        order = np.lexsort((sample_idx, chan_idx, ticks))
        return ticks[order], chan_idx[order], sample_idx[order]

    def write_csv(self, path: str | os.PathLike[str]) -> Path:
        """Long format, one row per sample: ``time_s,tick,signal,value``."""
        self.settle()
        chans = list(self._channels.values())
        text_values = [[format_value(ch.spec.kind, v) for v in ch._values] for ch in chans]
        ticks, chan_idx, sample_idx = self.merged_samples()
        times_s = self.seconds(ticks).tolist()
        names = [ch.spec.name for ch in chans]
        rows = ["time_s,tick,signal,value\n"]
        for time_s, tick, ci, si in zip(
            times_s, ticks.tolist(), chan_idx.tolist(), sample_idx.tolist(), strict=True
        ):
            rows.append(f"{time_s!r},{tick},{names[ci]},{text_values[ci][si]}\n")
        out = Path(path)
        with out.open("w", encoding="ascii", newline="") as stream:
            stream.writelines(rows)
        return out

    def write_vcd(self, path: str | os.PathLike[str], timescale: str = "auto") -> Path:
        """A VCD file for GTKWave; ``timescale`` "auto" picks the coarsest exact unit."""
        from cosim.sync.vcd import write_vcd  # deferred: vcd.py imports this module

        return write_vcd(self, path, timescale=timescale)


def format_value(kind: SignalKind, value: float | int) -> str:
    """A sample as text: repr for reals (round-trips exactly), 'x' for unknown digital."""
    if kind is SignalKind.REAL:
        return repr(float(value))
    if kind is SignalKind.DIGITAL and value == DIGITAL_X:
        return "x"
    return str(int(value))
