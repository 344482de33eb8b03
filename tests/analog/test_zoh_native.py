"""The native ZOH step and affine event scan (``_zohscan.c``) against the numpy reference.

The event values must be the bits of ``AffineEvent.value`` (so a crossing is seen where the
Python scan sees it); the states agree with numpy's to rounding (1e-12 relative here).
tests/testbenches/test_disk_native.py runs the whole seek both ways.
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim.analog.models.disk_actuator import LINEAR, SATURATED_HIGH, SATURATED_LOW, DiskActuator
from cosim.analog.solvers import SolverError
from cosim.analog.solvers.zoh import ZohSolver
from cosim.analog.solvers.zoh_native import event_table, native_advance

pytestmark = pytest.mark.skipif(native_advance() is None,
                                reason="the _zohscan extension is not built")


def _random_states(plant: DiskActuator, count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    scale = np.array([1.0, 1.0, 5e-3, 1.5, 12.0] + [1e-6, 1e-2] * (len(plant.states) > 5))
    states = rng.normal(size=(count, len(plant.states))) * scale
    states[:, 4] = plant.param("supply_V")
    return states


@pytest.mark.parametrize("resonance_hz", [0.0, 3000.0])
def test_event_values_are_the_bits_of_affine_event_value(resonance_hz: float) -> None:
    from cosim.analog.native import _zohscan  # type: ignore[attr-defined]

    plant = DiskActuator(resonance_hz=resonance_hz)
    for mode in (LINEAR, SATURATED_HIGH, SATURATED_LOW):
        plant.mode = mode
        specs = plant.events()
        forms = [spec.affine for spec in specs]
        assert all(form is not None for form in forms)
        table = event_table(forms, [s.direction for s in specs], len(plant.states), 1)
        assert table is not None
        for k, x in enumerate(_random_states(plant, 200, seed=mode + 7)):
            u = np.array([3.3 * ((k % 17) / 16.0)])
            native = np.empty(len(specs))
            _zohscan.values(table, x, u, native)
            expected = [plant.event_value(spec.name, 0.0, x, u) for spec in specs]
            assert native.tolist() == expected  # bit for bit


def test_a_quiet_step_agrees_with_numpy_and_both_see_the_same_crossings() -> None:
    plant = DiskActuator()
    native, python = ZohSolver(native=True), ZohSolver(native=False)
    crossings = 0
    for mode in (LINEAR, SATURATED_HIGH, SATURATED_LOW):
        plant.mode = mode
        for k, x in enumerate(_random_states(plant, 300, seed=11 + mode)):
            u = np.array([3.3 * ((k % 23) / 22.0)])
            h_s = (1 + (k * 37) % 4000) / 80e6
            got = native.advance_quiet(plant, 0.0, x, u, h_s)
            want = python.advance_quiet(plant, 0.0, x, u, h_s)
            assert (got is None) == (want is None)
            if got is None:
                crossings += 1
                assert native.quiet_outputs is None
            else:
                assert got.tolist() == pytest.approx(want.tolist(), rel=1e-12, abs=1e-15)
                assert native.quiet_outputs == pytest.approx(
                    plant.output(h_s, got, u).tolist(), rel=1e-12, abs=1e-12)
                assert python.quiet_outputs is None
    assert crossings > 10  # the sample states cross the switching surfaces often enough


def test_native_false_keeps_numpy_and_the_switches_turn_it_off(
        monkeypatch: pytest.MonkeyPatch) -> None:
    assert ZohSolver(native=False)._native is None
    assert ZohSolver()._native is not None
    for variable in ("COSIM_NATIVE_PLANT", "COSIM_FASTIO"):
        monkeypatch.setenv(variable, "0")
        assert ZohSolver()._native is None
        with pytest.raises(SolverError, match="_zohscan"):
            ZohSolver(native=True)
        monkeypatch.delenv(variable)


class _SquaredOutput(DiskActuator):
    """The disk with a position output that is not its linear form's C x + D u."""

    def output(self, t_s: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """As the disk's, with the position squared (tracks²)."""
        y = super().output(t_s, x, u)
        y[0] = y[0] * y[0]
        return y


def test_outputs_come_from_the_plant_when_they_are_not_its_linear_form() -> None:
    plant, solver = _SquaredOutput(), ZohSolver(native=True)
    x = plant.initial_state()
    x[2] = 1e-3
    got = solver.advance_quiet(plant, 0.0, x, np.array([1.65]), 1e-6)
    assert got is not None and solver.quiet_outputs is None
    plain = DiskActuator()
    assert solver.advance_quiet(plain, 0.0, x, np.array([1.65]), 1e-6) is not None
    assert solver.quiet_outputs is not None


def test_a_vector_the_c_step_cannot_take_goes_the_numpy_way() -> None:
    plant = DiskActuator()
    native, python = ZohSolver(native=True), ZohSolver(native=False)
    wide = np.repeat(plant.initial_state(), 2)
    x0 = wide[::2]  # the same state, not C-contiguous
    assert not x0.flags.c_contiguous
    u = np.array([2.0])
    got = native.advance_quiet(plant, 0.0, x0, u, 2e-5)
    want = python.advance_quiet(plant, 0.0, x0.copy(), u, 2e-5)
    assert got is not None and want is not None
    assert got.tobytes() == want.tobytes() and native.quiet_outputs is None
