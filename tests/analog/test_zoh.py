"""The exact ZOH solver against closed forms and a tight solve_ivp."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim.analog import LinearForm, Parameter, Plant, Signal, SolverError, parameter_table
from cosim.analog.models.mass_spring_damper import MassSpringDamper
from cosim.analog.models.pendulum import Pendulum
from cosim.analog.models.rc_lowpass import RcLowPass
from cosim.analog.solvers import ZohSolver
from tests.analog.plants import TwoMassChain


def _assert_within(actual: np.ndarray, expected: np.ndarray, tolerance: np.ndarray) -> None:
    """Per-state absolute tolerances (state units)."""
    error = np.abs(np.asarray(actual) - np.asarray(expected))
    assert np.all(error <= tolerance), f"error {error} exceeds {tolerance}"


def _schedule(seed: int, count: int, h_max_s: float,
              levels: tuple[float, ...]) -> list[tuple[float, float]]:
    """(interval s, held input) pairs from a seeded generator."""
    rng = np.random.default_rng(seed)
    return [(float(rng.uniform(1e-7, h_max_s)), float(rng.choice(levels))) for _ in range(count)]


@pytest.mark.parametrize("fast_path", [True, False])
def test_rc_matches_closed_form_across_input_changes(fast_path: bool) -> None:
    plant = RcLowPass()
    rc_s = plant.time_constant_s()
    solver = ZohSolver(fast_path=fast_path)
    # Positive levels keep v_out away from zero, so a relative error is meaningful.
    schedule = _schedule(seed=1, count=400, h_max_s=3 * rc_s, levels=(1.0, 3.3, 2.0, 0.5))
    steps: list[tuple[float, float]] = []  # (time of the input change, size of the change)
    t_s, x, previous_input_V = 0.0, np.zeros(1), 0.0
    worst = 0.0
    for h_s, input_V in schedule:
        steps.append((t_s, input_V - previous_input_V))
        previous_input_V = input_V
        t_next_s, x, events = solver.advance(plant, t_s, x, np.array([input_V]), t_s + h_s)
        assert t_next_s == t_s + h_s and events == []
        t_s = t_next_s
        # v(t) = sum over input steps of dU·(1 - exp(-(t - t_j)/RC)).
        exact_V = math.fsum(du * -math.expm1(-(t_s - t_j) / rc_s) for t_j, du in steps)
        worst = max(worst, abs(x[0] - exact_V) / abs(exact_V))
    assert worst < 1e-12


def _msd_closed_form(plant: MassSpringDamper, x0: np.ndarray, force_N: float,
                     t_s: float) -> np.ndarray:
    """Position and velocity t_s after (x0) under a constant force, any damping < 1 or = 1."""
    omega = plant.natural_frequency_rad_s()
    zeta = plant.damping_ratio()
    y0 = x0[0] - force_N / plant.param("stiffness_N_m")
    v0 = x0[1]
    if zeta == 1.0:
        decay = math.exp(-omega * t_s)
        y = decay * (y0 + (v0 + omega * y0) * t_s)
        v = decay * (v0 - omega * (v0 + omega * y0) * t_s)
    else:
        sigma = zeta * omega
        omega_d = omega * math.sqrt(1.0 - zeta**2)
        decay = math.exp(-sigma * t_s)
        cos, sin = math.cos(omega_d * t_s), math.sin(omega_d * t_s)
        y = decay * (y0 * cos + (v0 + sigma * y0) / omega_d * sin)
        v = decay * (v0 * cos - (sigma * v0 + omega**2 * y0) / omega_d * sin)
    return np.array([y + force_N / plant.param("stiffness_N_m"), v])


@pytest.mark.parametrize(("damping_N_s_m", "uses_eigen"), [(2.0, True), (20.0, False)])
def test_msd_matches_closed_form(damping_N_s_m: float, uses_eigen: bool) -> None:
    # 20 N·s/m is exactly critical for m = 0.1 kg, k = 1000 N/m: A is defective, so the
    # eigen route must step aside for expm.
    plant = MassSpringDamper(damping_N_s_m=damping_N_s_m)
    solver = ZohSolver()
    assert solver.discretisation(plant).uses_eigen is uses_eigen
    t_s, x = 0.0, np.array([1e-3, 0.0])
    position_scale_m, velocity_scale_m_s = 2e-3, 0.2
    for h_s, force_N in _schedule(seed=2, count=300, h_max_s=2e-3, levels=(0.0, 1.0, -0.5)):
        expected = _msd_closed_form(plant, x, force_N, h_s)
        t_s, x, _ = solver.advance(plant, t_s, x, np.array([force_N]), t_s + h_s)
        assert abs(x[0] - expected[0]) < 1e-13 * position_scale_m
        assert abs(x[1] - expected[1]) < 1e-13 * velocity_scale_m_s


def test_msd_matches_tight_solve_ivp() -> None:
    plant = MassSpringDamper()
    solver = ZohSolver()
    t_s, x, reference = 0.0, np.zeros(2), np.zeros(2)
    for h_s, force_N in _schedule(seed=3, count=60, h_max_s=5e-3, levels=(0.0, 2.0, -1.0)):
        u = np.array([force_N])
        t_s, x, _ = solver.advance(plant, t_s, x, u, t_s + h_s)
        sol = solve_ivp(lambda t, y, u=u: plant.derivatives(t, y, u), (0.0, h_s), reference,
                        method="DOP853", rtol=1e-12, atol=1e-16)
        reference = sol.y[:, -1]
        _assert_within(x, reference, 1e-12 * np.array([2e-3, 0.2]))


def test_eigen_route_agrees_with_expm_on_four_states() -> None:
    plant = TwoMassChain()
    fast, exact = ZohSolver(), ZohSolver(fast_path=False)
    assert fast.discretisation(plant).uses_eigen
    x_fast = x_exact = np.array([1e-3, 0.0, -2e-3, 0.1])
    t_s = 0.0
    for h_s, force_N in _schedule(seed=4, count=200, h_max_s=1e-3, levels=(0.0, 1.0, -2.0)):
        u = np.array([force_N])
        _, x_fast, _ = fast.advance(plant, t_s, x_fast, u, t_s + h_s)
        _, x_exact, _ = exact.advance(plant, t_s, x_exact, u, t_s + h_s)
        t_s += h_s
        _assert_within(x_fast, x_exact, 1e-12 * np.array([5e-3, 1.0, 5e-3, 1.0]))


class _DampedFreeMass(Plant):
    """A mass with viscous damping and no spring: A has the eigenvalue 0 (position)."""

    states = (Signal("position_m", "m"), Signal("velocity_m_s", "m/s"))
    inputs = (Signal("force_N", "N"),)
    outputs = states
    parameters = parameter_table(Parameter("rate_per_s", 50.0, "1/s"))

    def __init__(self, **overrides: float) -> None:
        super().__init__(**overrides)
        rate = self.param("rate_per_s")
        self._form = LinearForm(A=np.array([[0.0, 1.0], [0.0, -rate]]),
                                B=np.array([[0.0], [1.0]]), C=np.eye(2), D=np.zeros((2, 1)))

    def linear(self) -> LinearForm:
        return self._form

    def derivatives(self, t_s: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self._form.A @ x + self._form.B @ u


def test_zero_eigenvalue_uses_the_series_limit() -> None:
    plant = _DampedFreeMass()
    solver = ZohSolver()
    assert solver.discretisation(plant).uses_eigen
    rate = plant.param("rate_per_s")
    x0 = np.array([0.2, -1.0])
    for h_s in (1e-9, 1e-5, 0.01, 0.5):
        _, x, _ = solver.advance(plant, 0.0, x0, np.array([3.0]), h_s)
        v_inf = 3.0 / rate
        decay = -math.expm1(-rate * h_s)  # 1 - e^{-rate h}
        v = v_inf + (x0[1] - v_inf) * (1.0 - decay)
        p = x0[0] + v_inf * h_s + (x0[1] - v_inf) * decay / rate
        np.testing.assert_allclose(x, [p, v], rtol=1e-13, atol=1e-16)


def test_expm_cache_is_bounded_lru() -> None:
    plant = MassSpringDamper()
    solver = ZohSolver(fast_path=False, cache_size=4)
    disc = solver.discretisation(plant)
    for k in range(10):
        solver.advance(plant, 0.0, np.zeros(2), np.ones(1), 1e-5 * (k + 1))
    assert disc.cached_lengths() == 4
    # A hit returns the identical matrices, so cached and fresh results are the same bits.
    first = disc.matrices(1e-4)
    assert disc.matrices(1e-4) is first


def test_zero_interval_and_bad_arguments() -> None:
    plant = RcLowPass()
    solver = ZohSolver()
    t_s, x, events = solver.advance(plant, 1.0, np.array([0.7]), np.array([3.0]), 1.0)
    assert (t_s, x[0], events) == (1.0, 0.7, [])
    with pytest.raises(ValueError, match="backwards"):
        solver.advance(plant, 1.0, np.zeros(1), np.zeros(1), 0.5)
    with pytest.raises(ValueError, match="state has shape"):
        solver.advance(plant, 0.0, np.zeros(2), np.zeros(1), 1e-3)
    with pytest.raises(ValueError, match="input has shape"):
        solver.advance(plant, 0.0, np.zeros(1), np.zeros(2), 1e-3)
    with pytest.raises(SolverError, match=r"linear plant, but Pendulum\.linear\(\) returned None"):
        solver.advance(Pendulum(), 0.0, np.zeros(2), np.zeros(1), 1e-3)


def test_advance_does_not_modify_its_arguments() -> None:
    plant = MassSpringDamper()
    x0, u = np.array([1e-3, 0.0]), np.array([1.0])
    _, x1, _ = ZohSolver().advance(plant, 0.0, x0, u, 1e-3)
    np.testing.assert_array_equal(x0, [1e-3, 0.0])
    assert x1 is not x0


def test_states_along_an_interval_are_the_states_at_its_samples() -> None:
    plant = TwoMassChain()
    disc = ZohSolver().discretisation(plant)
    x0, u = np.array([1e-3, 0.0, -2e-3, 0.1]), np.array([0.5])
    states = disc.states_along(x0, u, 2e-3, 4)
    assert states.shape == (4, 4)
    for k, row in enumerate(states, start=1):
        _assert_within(row, disc.state_at(x0, u, 2e-3 * k / 4), 1e-15 * np.array([5e-3, 1.0,
                                                                                   5e-3, 1.0]))
    # The last row is the end state, and a cached interval gives the propagated bits.
    np.testing.assert_array_equal(disc.states_along(x0, u, 2e-3, 1)[0],
                                  disc.propagate(x0, u, 2e-3))


@pytest.mark.parametrize("fast_path", [True, False])
def test_a_cache_hit_gives_the_bits_of_a_fresh_solver(fast_path: bool) -> None:
    # Results are a pure function of (x0, u, h): what the cache holds never shows.
    plant = TwoMassChain()
    warm = ZohSolver(fast_path=fast_path, cache_size=8)
    x0, u = np.array([1e-3, 0.0, -2e-3, 0.1]), np.array([1.0])
    for h_s in (1e-4, 2e-4, 1e-4, 3e-4):
        warm.advance(plant, 0.0, x0, u, h_s)
    for h_s in (1e-4, 3e-4, 5e-4):
        _, from_warm, _ = warm.advance(plant, 0.0, x0, u, h_s)
        _, from_cold, _ = ZohSolver(fast_path=fast_path).advance(plant, 0.0, x0, u, h_s)
        assert from_warm.tobytes() == from_cold.tobytes()


def test_eigen_route_with_complex_real_and_zero_modes_agrees_with_expm() -> None:
    # The disk actuator's linear mode: two real poles, a complex pair and a zero mode.
    from cosim.analog.models.disk_actuator import DiskActuator

    plant = DiskActuator()
    fast, exact = ZohSolver(), ZohSolver(fast_path=False)
    eigenvalues = np.linalg.eigvals(plant.linear().A)
    assert np.any(eigenvalues == 0.0) and np.any(eigenvalues.imag != 0.0)
    assert fast.discretisation(plant).uses_eigen
    x0 = np.array([0.3, 0.2, 1e-3, 0.5, 12.0])
    for h_s in (1e-7, 2.775e-6, 4.1667e-5, 1e-3):
        a, b = fast.discretisation(plant), exact.discretisation(plant)
        u = np.array([2.0])
        _assert_within(a.propagate(x0, u, h_s), b.propagate(x0, u, h_s),
                       1e-13 * np.array([1.0, 1.0, 1e-2, 1.0, 12.0]))


def test_cache_holds_at_most_cache_size_lengths_and_four_matrices_each() -> None:
    plant = MassSpringDamper()
    disc = ZohSolver(cache_size=4).discretisation(plant)
    x0, u = np.zeros(2), np.ones(1)
    for k in range(1, 10):
        disc.states_along(x0, u, 1e-4 * k, 8)  # eight matrices per length
    assert disc.cached_lengths() == 2  # 16 matrices = 4 lengths x 4
    phi_minus_i, gamma = disc.matrices(1e-4)
    assert disc.matrices(1e-4)[0] is phi_minus_i
    with pytest.raises(ValueError, match="read-only"):
        gamma[0, 0] = 1.0


@pytest.mark.parametrize("resonance_hz", [0.0, 3000.0])
def test_advance_quiet_gives_advances_bits_or_hands_an_event_back(resonance_hz: float) -> None:
    from cosim.analog.models.disk_actuator import DiskActuator

    quiet_plant, plant = DiskActuator(resonance_hz=resonance_hz), DiskActuator(
        resonance_hz=resonance_hz)
    # The numpy path's property (the native one agrees to rounding: test_zoh_native.py).
    quiet_solver, solver = ZohSolver(native=False), ZohSolver(native=False)
    x_quiet = x = plant.initial_state()
    quiet_plant.initial_state()
    u = np.array([3.3])  # full current: the bridge saturates on the way
    t_s, handed_back = 0.0, 0
    for k in range(1, 200):
        h_s = (3333 + 97 * (k % 3)) / 80e6
        quiet = quiet_solver.advance_quiet(quiet_plant, t_s, x_quiet, u, t_s + h_s)
        t_next, x, located = solver.advance(plant, t_s, x, u, t_s + h_s)
        if quiet is None:
            handed_back += 1
            assert located  # only an event makes it give up
            _, x_quiet, _ = quiet_solver.advance(quiet_plant, t_s, x_quiet, u, t_s + h_s)
        else:
            assert not located and t_next == t_s + h_s
            x_quiet = quiet
        assert x_quiet.tobytes() == x.tobytes() and quiet_plant.mode == plant.mode
        t_s = t_next
    assert handed_back >= 1
