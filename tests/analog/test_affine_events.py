"""Affine event declarations: their values, the compiled ZOH scan, and that declaring them
changes nothing the solver finds."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from cosim.analog import EventSpec, SolverError, ZohSolver
from cosim.analog.models.disk_actuator import DESATURATION_HYSTERESIS_V, DiskActuator
from cosim.analog.plant import AffineEvent
from cosim.analog.solvers.events import compile_affine_scan, crossed
from tests.analog.plants import PositionZeroMsd


def test_value_is_the_largest_row_with_input_terms_and_offsets() -> None:
    form = AffineEvent(C=[[2.0, -1.0], [0.0, 3.0]], D=[[0.5], [0.0]], e=[1.0, -4.0])
    x, u = np.array([0.25, 2.0]), np.array([3.0])
    assert form.value(x, u) == max(2.0 * 0.25 - 2.0 + 0.5 * 3.0 + 1.0, 3.0 * 2.0 - 4.0)
    assert form.value([0.25, 2.0], [3.0]) == form.value(x, u)  # lists work too
    # Zero coefficients are skipped, unit ones are written without a product.
    assert form.expression == "max(2.0*x[0] - x[1] + 0.5*u[0] + 1.0, 3.0*x[1] - 4.0)"
    assert AffineEvent(C=[[0.0, 0.0]]).expression == "0.0"


def test_absolute_value_as_two_rows_is_bit_exact() -> None:
    # |c x| - e = max(c x - e, -c x - e): each row rounds like the absolute value would.
    c = np.array([25.13274123, -15.88274123, 0.0, 1.6666666666666667, -1.0])
    form = AffineEvent(C=[c, -c], e=-1.3)
    rng = np.random.default_rng(7)
    for x in rng.normal(size=(500, 5)) * [1.0, 1.0, 1e-2, 1.0, 12.0]:
        dot = ((25.13274123 * x[0] - 15.88274123 * x[1]) + 1.6666666666666667 * x[3]) - x[4]
        assert form.value(x, np.zeros(0)) == abs(dot) - 1.3


def test_forms_are_read_only_and_checked() -> None:
    form = AffineEvent(C=[[1.0, 2.0]], e=0.5)
    with pytest.raises(ValueError, match="read-only"):
        form.C[0, 0] = 3.0
    np.testing.assert_array_equal(form.e, [0.5])
    assert form.D.shape == (1, 0)
    with pytest.raises(ValueError, match="inconsistent shapes"):
        AffineEvent(C=[[1.0], [2.0]], D=[[1.0]])
    with pytest.raises(ValueError, match="e has shape"):
        AffineEvent(C=[[1.0]], e=[1.0, 2.0])
    with pytest.raises(ValueError, match="finite"):
        AffineEvent(C=[[math.inf]])


def test_event_spec_compares_without_its_form() -> None:
    form = AffineEvent(C=[[1.0]])
    assert EventSpec("edge", +1, form) == EventSpec("edge", +1)
    assert EventSpec("edge", +1, form).affine is form


def test_default_event_value_evaluates_a_declared_form() -> None:
    class Declared(PositionZeroMsd):
        _EVENTS = (EventSpec("position_zero", 0, AffineEvent(C=[[1.0, 0.0]], e=-1e-3)),)

        def events(self) -> tuple[EventSpec, ...]:
            return self._EVENTS

        def event_value(self, name: str, t_s: float, x: np.ndarray, u: np.ndarray) -> float:
            return super(PositionZeroMsd, self).event_value(name, t_s, x, u)

    plant = Declared()
    assert plant.event_value("position_zero", 0.0, np.array([3e-3, 1.0]), np.zeros(1)) == 2e-3
    with pytest.raises(KeyError, match="known events: position_zero"):
        plant.event_value("other", 0.0, np.zeros(2), np.zeros(1))


_EDGE_VALUES = (-1.0, -1e-300, -0.0, 0.0, 5e-324, 1.0, math.nan)


@pytest.mark.parametrize("direction", [-1, 0, 1])
def test_compiled_scan_crosses_exactly_when_crossed_says_so(direction: int) -> None:
    # g = x[0]: the scan sees the states themselves as event values.
    scan = compile_affine_scan((AffineEvent(C=[[1.0]]),), (direction,))
    for before, after in itertools.product(_EDGE_VALUES, repeat=2):
        assert scan([before], [[after]], []) == crossed(direction, before, after), (before, after)


def test_compiled_scan_checks_every_consecutive_pair_of_every_event() -> None:
    forms = (AffineEvent(C=[[1.0, 0.0]]), AffineEvent(C=[[0.0, 1.0]], e=-2.0))
    scan = compile_affine_scan(forms, (+1, -1))
    start = [-1.0, 3.0]
    assert not scan(start, [[-0.5, 2.5], [-0.1, 2.1]], [])
    assert scan(start, [[-0.5, 2.5], [0.0, 2.1]], [])        # the first rises to 0
    assert scan(start, [[-0.5, 2.5], [-0.1, 2.0]], [])       # the second falls to 0
    assert not scan(start, [[-0.5, 2.5], [-0.6, 3.0]], [])   # wrong directions only
    assert not scan(start, [], [])


class _Undeclared(DiskActuator):
    """The disk actuator with its events' affine forms withheld from the solver."""

    def events(self) -> tuple[EventSpec, ...]:
        return tuple(dataclasses.replace(spec, affine=None) for spec in super().events())


def _seek(plant: DiskActuator, solver: ZohSolver) -> tuple[list[np.ndarray], list[tuple]]:
    """A full-current push into saturation and back, in marks of 41.67 µs, as the servo
    does (a command change 2.775 µs into each mark)."""
    x, t_s = plant.initial_state(), 0.0
    states, events = [], []
    mark_s, delay_s = 1 / 24_000, 2.775e-6
    for k in range(200):
        command_V = 3.3 if k < 60 else (0.0 if k < 110 else 1.65)
        for t_next_s, u in ((k * mark_s + delay_s, command_V), ((k + 1) * mark_s, command_V)):
            while t_s < t_next_s:
                t_s, x, located = solver.advance(plant, t_s, x, np.array([u]), t_next_s)
                events += [(e.name, e.time_s, e.state.tobytes()) for e in located]
                if not located:
                    break
            states.append(x.copy())
    return states, events


@pytest.mark.parametrize("resonance_hz", [0.0, 3000.0])
def test_declared_forms_find_the_same_bits_as_event_value(resonance_hz: float) -> None:
    declared, declared_events = _seek(DiskActuator(resonance_hz=resonance_hz), ZohSolver())
    generic, generic_events = _seek(_Undeclared(resonance_hz=resonance_hz), ZohSolver())
    names = [name for name, _, _ in declared_events]
    assert "saturate" in names and "desaturate_low" in names  # the scan really had work
    assert declared_events == generic_events
    for a, b in zip(declared, generic, strict=True):
        assert a.tobytes() == b.tobytes()


def test_disk_event_values_are_their_forms() -> None:
    plant = DiskActuator(resonance_hz=2500.0)
    rng = np.random.default_rng(3)
    for x in rng.normal(size=(300, len(plant.states))) * [1, 1, 1e-2, 1, 12, 1e-6, 1e-2]:
        v_req, speed = plant.required_voltage_V(x), plant.head_velocity_m_s(x)
        expected = {"saturate": abs(v_req) - x[4],
                    "desaturate_high": v_req - x[4] + DESATURATION_HYSTERESIS_V,
                    "desaturate_low": v_req + x[4] - DESATURATION_HYSTERESIS_V,
                    "overspeed": abs(speed) - plant.param("velocity_limit_m_s")}
        for name, value in expected.items():
            assert plant.event_value(name, 0.0, x, np.zeros(1)) == value


def test_a_form_of_the_wrong_size_is_refused() -> None:
    class Misdeclared(PositionZeroMsd):
        def events(self) -> tuple[EventSpec, ...]:
            return (EventSpec("position_zero", 0, AffineEvent(C=[[1.0, 0.0, 0.0]])),)

    with pytest.raises(SolverError, match=r"affine event 'position_zero' has C\(1, 3\)"):
        ZohSolver().advance(Misdeclared(), 0.0, np.array([1e-3, 0.0]), np.zeros(1), 1e-3)
