"""The trace recorder: compression, lookup, monotonic ticks, NPZ/CSV/VCD output."""

from __future__ import annotations

import math
import struct
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.sync.trace import DIGITAL_X, ChannelSpec, RealChannelGroup, SignalKind, Trace
from cosim.sync.vcd import choose_timescale, identifier_codes, parse_timescale, read_vcd

REAL, DIGITAL, INTEGER = SignalKind.REAL, SignalKind.DIGITAL, SignalKind.INTEGER


def small_trace() -> Trace:
    """Three kinds, hierarchical names, a repeat, an unknown level and a negative register."""
    trace = Trace(tick_hz=1000)
    v_out = trace.channel(ChannelSpec("plant.v_out", REAL, unit="V", description="output"))
    pa3 = trace.channel(ChannelSpec("gpio.PA3", DIGITAL))
    state = trace.channel(ChannelSpec("fw.state", INTEGER, width_bits=8))
    v_out.record(0, 0.5)
    pa3.record(0, 0)
    pa3.record(1, 1)
    state.record(1, 3)
    pa3.record(1, 1)  # repeat: dropped
    v_out.record(2, 0.25)
    v_out.record(2, 0.125)  # same tick, kept: reals keep every sample
    pa3.record(3, DIGITAL_X)
    state.record(3, -1)
    return trace


# -- channels --------------------------------------------------------------------------------


def test_channels_are_created_once_and_named_hierarchically() -> None:
    trace = small_trace()
    assert trace.names() == ["plant.v_out", "gpio.PA3", "fw.state"]
    assert "gpio.PA3" in trace and "gpio.PA4" not in trace
    spec = ChannelSpec("gpio.PA3", DIGITAL)
    assert trace.channel(spec) is trace.get("gpio.PA3")
    with pytest.raises(ValueError, match=r"gpio\.PA3"):
        trace.channel(ChannelSpec("gpio.PA3", INTEGER, width_bits=4))
    with pytest.raises(KeyError, match=r"plant\.v_out, gpio\.PA3, fw\.state"):
        trace.get("irq.SysTick")


@pytest.mark.parametrize(
    ("name", "kind", "width"),
    [
        ("", REAL, 1),
        ("a..b", REAL, 1),
        ("a b", REAL, 1),
        ("x,y", REAL, 1),
        ("d", DIGITAL, 2),
        ("r", INTEGER, 0),
        ("r", INTEGER, 65),
    ],
)
def test_bad_specs_are_refused(name: str, kind: SignalKind, width: int) -> None:
    with pytest.raises(ValueError):
        ChannelSpec(name, kind, width_bits=width)


def test_digital_and_integer_keep_changes_only_real_keeps_every_sample() -> None:
    trace = Trace(tick_hz=1)
    pin = trace.channel(ChannelSpec("gpio.PB0", DIGITAL))
    reg = trace.channel(ChannelSpec("fw.reg", INTEGER, width_bits=16))
    adc = trace.channel(ChannelSpec("plant.adc", REAL, unit="V"))
    for tick, level in enumerate([0, 0, 1, 1, 1, 0, 0, True, False]):
        pin.record(tick, level)
        reg.record(tick, 7 if tick < 4 else 9)
        adc.record(tick, 1.0)
    assert pin.ticks().tolist() == [0, 2, 5, 7, 8]
    assert pin.values().tolist() == [0, 1, 0, 1, 0]
    assert reg.ticks().tolist() == [0, 4] and reg.values().tolist() == [7, 9]
    assert len(adc) == 9 and adc.values().dtype == np.float64
    assert pin.ticks().dtype == np.int64 and pin.values().dtype == np.int64


def test_value_at_is_a_zero_order_hold() -> None:
    trace = small_trace()
    v_out, pa3 = trace.get("plant.v_out"), trace.get("gpio.PA3")
    assert v_out.value_at(0) == 0.5 and v_out.value_at(1) == 0.5
    assert v_out.value_at(2) == 0.125  # the last of two samples at tick 2
    assert v_out.value_at(10**9) == 0.125
    assert pa3.value_at(2) == 1 and pa3.value_at(3) == DIGITAL_X
    with pytest.raises(ValueError, match="first sample at tick 1"):
        trace.get("fw.state").value_at(0)
    with pytest.raises(ValueError, match="no samples"):
        trace.channel(ChannelSpec("irq.SysTick", DIGITAL)).value_at(5)


def test_ticks_must_not_decrease() -> None:
    trace = Trace(tick_hz=1)
    pin = trace.channel(ChannelSpec("gpio.PA0", DIGITAL))
    adc = trace.channel(ChannelSpec("plant.i", REAL, unit="A"))
    with pytest.raises(ValueError, match="non-decreasing"):
        adc.record(-1, 0.0)
    pin.record(10, 1)
    pin.record(10, 0)  # equal ticks are fine
    pin.record(20, 0)  # dropped as a repeat, but it still moves the clock on
    with pytest.raises(ValueError, match="tick 15 is before tick 20"):
        pin.record(15, 1)
    with pytest.raises(TypeError, match="tick must be an int"):
        adc.record(1.5, 2.0)  # type: ignore[arg-type]
    assert len(pin) == 2 and len(adc) == 0  # failed records leave nothing behind


def test_a_group_records_as_a_record_per_channel_would() -> None:
    grouped, single = Trace(tick_hz=1), Trace(tick_hz=1)
    names = ("plant.a", "plant.b", "plant.c")
    group = RealChannelGroup([grouped.channel(ChannelSpec(n, REAL)) for n in names])
    channels = [single.channel(ChannelSpec(n, REAL)) for n in names]
    for tick, values in ((0, [0.5, 1.0, -2.0]), (3, (0.5, 0.5, 0.5)), (3, [1e-300, 2.0, 3.0])):
        group.record(tick, values)
        for channel, value in zip(channels, values, strict=True):
            channel.record(tick, value)
    for name in names:
        assert grouped.get(name).ticks().tolist() == single.get(name).ticks().tolist()
        assert grouped.get(name).values().tobytes() == single.get(name).values().tobytes()
    with pytest.raises(ValueError, match="tick 2 is before tick 3"):
        group.record(2, [0.0, 0.0, 0.0])
    with pytest.raises(TypeError, match="tick must be an int"):
        group.record(4.0, [0.0, 0.0, 0.0])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="2 values for 3 channels"):
        group.record(5, [0.0, 0.0])
    with pytest.raises(TypeError, match="REAL channels only"):
        RealChannelGroup([grouped.channel(ChannelSpec("pin.x", DIGITAL))])
    assert [len(grouped.get(n)) for n in names] == [3, 3, 3]


def test_levels_and_widths_are_checked() -> None:
    trace = Trace(tick_hz=1)
    pin = trace.channel(ChannelSpec("gpio.PA1", DIGITAL))
    with pytest.raises(ValueError, match="digital level"):
        pin.record(0, 2)
    byte = trace.channel(ChannelSpec("fw.byte", INTEGER, width_bits=8))
    byte.record(0, 255)
    byte.record(1, -128)
    for bad in (256, -129):
        with pytest.raises(ValueError, match="does not fit 8 bits"):
            byte.record(2, bad)
    wide = trace.channel(ChannelSpec("fw.u64", INTEGER, width_bits=64))
    wide.record(0, 2**64 - 1)  # stored as its int64 bit pattern
    wide.record(1, 2**64 - 1)
    assert wide.values().tolist() == [-1]


# -- NPZ and CSV --------------------------------------------------------------------------------


def test_npz_round_trip_is_bit_exact_and_deterministic(tmp_path: Path) -> None:
    trace = small_trace()
    odd = trace.channel(ChannelSpec("plant.odd", REAL, unit="Ω"))
    payload_nan = struct.unpack("<d", struct.pack("<Q", 0x7FF8_0000_DEAD_BEEF))[0]
    for tick, value in enumerate([payload_nan, -0.0, math.inf, 5e-324, 0.1]):
        odd.record(tick, value)
    trace.channel(ChannelSpec("fw.wide", INTEGER, width_bits=64)).record(0, -(2**63))
    trace.channel(ChannelSpec("irq.SysTick", DIGITAL, description="never fired"))

    first = trace.write_npz(tmp_path / "a.npz")
    second = trace.write_npz(tmp_path / "b.npz")
    assert first.read_bytes() == second.read_bytes()
    with zipfile.ZipFile(first) as archive:
        assert {info.date_time for info in archive.infolist()} == {(1980, 1, 1, 0, 0, 0)}
    with np.load(first) as data:
        assert int(data["tick_hz"]) == 1000
        assert data["plant.v_out__tick"].tolist() == [0, 2, 2]

    loaded = Trace.read_npz(first)
    assert loaded.tick_hz == trace.tick_hz and loaded.names() == trace.names()
    for name in trace.names():
        before, after = trace.get(name), loaded.get(name)
        assert after.spec == before.spec
        assert after.ticks().tobytes() == before.ticks().tobytes()
        assert after.values().tobytes() == before.values().tobytes()
        assert after.values().dtype == before.values().dtype
    pa3 = loaded.get("gpio.PA3")
    pa3.record(4, DIGITAL_X)  # the loaded channel remembers its last value and tick
    assert len(pa3) == 3
    with pytest.raises(ValueError):
        pa3.record(2, 0)


def test_csv_is_long_format_in_a_fixed_order(tmp_path: Path) -> None:
    path = small_trace().write_csv(tmp_path / "trace.csv")
    assert path.read_text() == (
        "time_s,tick,signal,value\n"
        "0.0,0,plant.v_out,0.5\n"
        "0.0,0,gpio.PA3,0\n"
        "0.001,1,gpio.PA3,1\n"
        "0.001,1,fw.state,3\n"
        "0.002,2,plant.v_out,0.25\n"
        "0.002,2,plant.v_out,0.125\n"
        "0.003,3,gpio.PA3,x\n"
        "0.003,3,fw.state,-1\n"
    )


def test_to_arrays_gives_seconds() -> None:
    arrays = small_trace().to_arrays()
    time_s, values = arrays["plant.v_out"]
    assert time_s.tolist() == [0.0, 0.002, 0.002] and values.tolist() == [0.5, 0.25, 0.125]
    assert Trace(50_000_000).seconds(np.array([50_000_000, 1])).tolist() == [1.0, 2e-8]


# -- VCD ----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("tick_hz", "unit", "units_per_tick", "exact"),
    [
        (50_000_000, "10ns", 2, True),  # 20 ns a tick
        (80_000_000, "100ps", 125, True),  # 12.5 ns a tick
        (48_000_000, "1ps", 20833, False),  # 20.833... ns a tick: rounded to 1 ps
        (1, "1s", 1, True),
        (10, "100ms", 1, True),
        (1_000_000_000, "1ns", 1, True),
        (3, "1ps", 333333333333, False),
    ],
)
def test_timescale_is_the_coarsest_exact_unit(
    tick_hz: int, unit: str, units_per_tick: int, exact: bool
) -> None:
    scale = choose_timescale(tick_hz)
    assert (scale.text, scale.time_of(1), scale.exact) == (unit, units_per_tick, exact)


def test_rounded_timescale_rounds_to_nearest_and_keeps_order() -> None:
    scale = choose_timescale(48_000_000)
    assert scale.time_of(2) == 41667  # 41666.67 ps
    assert scale.time_of(48_000_000) == 10**12  # whole seconds stay exact
    times = [scale.time_of(tick) for tick in range(1000)]
    assert times == sorted(set(times))


def test_explicit_timescale() -> None:
    assert parse_timescale("1ns", 50_000_000).time_of(3) == 60
    assert parse_timescale("100 us", 1000).time_of(1) == 10
    with pytest.raises(ValueError, match="timescale"):
        parse_timescale("5ns", 1000)


def test_identifier_codes_are_short_unique_and_printable() -> None:
    source = identifier_codes()
    codes = [next(source) for _ in range(20_000)]
    assert len(set(codes)) == len(codes)
    assert codes[0] == "!" and codes[93] == "~" and codes[94] == "!!"
    assert all(33 <= ord(char) <= 126 for code in codes for char in code)
    assert max(len(code) for code in codes) == 3


def test_vcd_header_with_200_channels(tmp_path: Path) -> None:
    trace = Trace(tick_hz=50_000_000)
    for index in range(200):
        kind = (REAL, DIGITAL, INTEGER)[index % 3]
        spec = ChannelSpec(
            f"group{index % 7}.sub{index % 2}.sig{index}",
            kind,
            width_bits=12 if kind is INTEGER else 1,
        )
        trace.channel(spec).record(index, 1)
    path = trace.write_vcd(tmp_path / "many.vcd")
    text = path.read_text()
    header = text[: text.index("$enddefinitions")]
    assert "$date" not in text and "$version cosim $end" in header
    assert "$timescale 10ns $end" in header
    assert header.count("$scope") == header.count("$upscope") == 1 + 7 + 14

    data = read_vcd(path)
    assert len(data.vars) == 200
    assert all(33 <= ord(char) <= 126 for code in data.vars for char in code)
    assert sorted(var.name for var in data.vars.values()) == sorted(
        f"cosim.{name}" for name in trace.names()
    )
    widths = {var.name: (var.var_type, var.width_bits) for var in data.vars.values()}
    assert widths["cosim.group0.sub0.sig0"] == ("real", 64)
    assert widths["cosim.group1.sub1.sig1"] == ("wire", 1)
    assert widths["cosim.group2.sub0.sig2"] == ("wire", 12)
    assert "cosim.group3.sub1" in data.scopes


def test_small_vcd_is_exactly_as_expected(tmp_path: Path) -> None:
    path = small_trace().write_vcd(tmp_path / "small.vcd")
    assert path.read_text() == (
        "$version cosim $end\n"
        "$comment\n"
        "tick_hz 1000; one tick = 1 x 1ms\n"
        "plant.v_out [V] output\n"
        "$end\n"
        "$timescale 1ms $end\n"
        "$scope module cosim $end\n"
        "$scope module plant $end\n"
        "$var real 64 ! v_out $end\n"
        "$upscope $end\n"
        "$scope module gpio $end\n"
        '$var wire 1 " PA3 $end\n'
        "$upscope $end\n"
        "$scope module fw $end\n"
        "$var wire 8 # state [7:0] $end\n"
        "$upscope $end\n"
        "$upscope $end\n"
        "$enddefinitions $end\n"
        "#0\n"
        "$dumpvars\n"
        "r0.5 !\n"
        '0"\n'
        "bx #\n"
        "$end\n"
        "#1\n"
        '1"\n'
        "b11 #\n"
        "#2\n"
        "r0.25 !\n"
        "r0.125 !\n"
        "#3\n"
        'x"\n'
        "b11111111 #\n"
    )


def test_vcd_parses_back_to_the_recorded_samples(tmp_path: Path) -> None:
    trace = Trace(tick_hz=48_000_000)
    rng = np.random.default_rng(1)
    analog = trace.channel(ChannelSpec("plant.v_out", REAL, unit="V"))
    pin = trace.channel(ChannelSpec("gpio.PA3", DIGITAL))
    reg = trace.channel(ChannelSpec("fw.control_output", INTEGER, width_bits=12))
    trace.channel(ChannelSpec("irq.SysTick", DIGITAL))  # never recorded: stays x
    for tick in range(0, 3000, 3):
        analog.record(tick, float(rng.normal()))
        pin.record(tick + 1, int(rng.integers(0, 2)))
        reg.record(tick + 2, int(rng.integers(-2048, 4096)))
    path = trace.write_vcd(tmp_path / "check.vcd")
    data = read_vcd(path)
    assert data.timescale == "1ps"
    scale = choose_timescale(trace.tick_hz)
    for name in ("plant.v_out", "gpio.PA3", "fw.control_output"):
        channel = trace.get(name)
        mask = (1 << channel.spec.width_bits) - 1
        expected = [
            (scale.time_of(tick), value if channel.spec.kind is REAL else value & mask)
            for tick, value in zip(channel.ticks().tolist(), channel.values().tolist(), strict=True)
        ]
        changes = [change for change in data.changes[f"cosim.{name}"] if change[1] != "x"]
        assert changes == expected, name  # reals compare exactly: %.17g round-trips
    assert data.changes["cosim.irq.SysTick"] == [(0, "x")]
    assert data.changes["cosim.gpio.PA3"][0] == (0, "x")  # first sample is at tick 1
    assert path.read_bytes() == trace.write_vcd(tmp_path / "again.vcd").read_bytes()


# -- cost ---------------------------------------------------------------------------------------


def test_a_million_records_are_cheap() -> None:
    samples = 1_000_000
    trace = Trace(tick_hz=50_000_000)
    analog = trace.channel(ChannelSpec("plant.v_out", REAL, unit="V"))
    pin = trace.channel(ChannelSpec("gpio.PA3", DIGITAL))
    record_real, record_pin = analog.record, pin.record
    start = time.perf_counter()
    for tick in range(samples):
        record_real(tick, 0.5)
    real_ns = (time.perf_counter() - start) / samples * 1e9
    start = time.perf_counter()
    for tick in range(samples):
        record_pin(tick, tick & 1)
    digital_ns = (time.perf_counter() - start) / samples * 1e9
    print(f"record cost: real {real_ns:.0f} ns, digital toggling {digital_ns:.0f} ns")
    assert len(analog) == len(pin) == samples
    assert analog.ticks()[-1] == samples - 1 and pin.values()[-1] == 1
    assert real_ns < 3000 and digital_ns < 3000  # ~0.2 µs on a desktop; generous for CI


def test_a_block_and_a_held_value_record_as_records_per_tick_would() -> None:
    blocked, single = Trace(tick_hz=1), Trace(tick_hz=1)
    names = ("plant.a", "plant.b")
    group = RealChannelGroup([blocked.channel(ChannelSpec(n, REAL)) for n in names])
    channels = [single.channel(ChannelSpec(n, REAL)) for n in names]
    ticks, columns = [2, 5, 5, 9], [[0.5, 1.5, -0.0, 2.0], [3.0, 3.0, 3.0, 1e-300]]
    group.record_block(ticks, columns)
    for k, tick in enumerate(ticks):
        for channel, column in zip(channels, columns, strict=True):
            channel.record(tick, column[k])
    for name in names:
        assert blocked.get(name).ticks().tolist() == single.get(name).ticks().tolist()
        assert blocked.get(name).values().tobytes() == single.get(name).values().tobytes()
    with pytest.raises(ValueError, match="tick 8 is before tick 9"):
        group.record_block([8], [[0.0], [0.0]])
    with pytest.raises(ValueError, match="non-decreasing"):
        group.record_block([10, 9], [[0.0, 0.0], [0.0, 0.0]])
    held, each = Trace(tick_hz=1), Trace(tick_hz=1)
    for kind in (REAL, DIGITAL, SignalKind.INTEGER):
        name = f"x.{kind.value}"
        spec = ChannelSpec(name, kind, width_bits=8 if kind is SignalKind.INTEGER else 1)
        a, b = held.channel(spec), each.channel(spec)
        for ticks_held, value in ((range(0, 10, 3), 1), (range(12, 13), 1), (range(15, 30, 5), 0)):
            a.record_held(ticks_held, value)
            for tick in ticks_held:
                b.record(tick, value)
        assert a.ticks().tolist() == b.ticks().tolist(), name
        assert a.values().tolist() == b.values().tolist(), name
        assert a._last_tick == b._last_tick  # a later record is checked against the same tick


def test_producers_settle_before_every_read(tmp_path: Path) -> None:
    trace = Trace(tick_hz=10)
    channel = trace.channel(ChannelSpec("fw.x", SignalKind.INTEGER, width_bits=8))
    pending = [(3, 7)]

    def settle() -> None:
        while pending:
            channel.record(*pending.pop(0))

    trace.add_settler(settle)
    assert trace.get("fw.x").values().tolist() == [7]
    pending.append((4, 8))
    assert trace.to_arrays()["fw.x"][1].tolist() == [7, 8]
    pending.append((5, 9))
    trace.write_csv(tmp_path / "t.csv")
    assert not pending and len(trace.channels()[0]) == 3
