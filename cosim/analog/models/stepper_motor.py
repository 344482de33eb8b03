"""A bipolar hybrid stepper motor on the two channels of an L298N (seed 001 §9: the
simulator's designers preferred stepper motors, 1.8 degrees a step).

200 full steps a revolution: 50 rotor pole pairs (N) and two phase windings A and B,
each a resistance R and inductance L with a back-EMF. With theta the rotor angle,

    L di_a/dt = v_a - R i_a + K w sin(N theta)
    L di_b/dt = v_b - R i_b - K w cos(N theta)
    T         = K (-i_a sin(N theta) + i_b cos(N theta)) - T_d sin(4 N theta)
    J dw/dt   = T - B w - Coulomb friction

(the electrical power K w (-i_a sin + i_b cos) equals the mechanical T w, so the
torque and back-EMF constants are one K). The detent torque T_d sin(4 N theta) has one
period per full step; its stable points are the one-phase-on positions. J is rotor plus
load inertia; B is viscous friction.

Dry friction is exact, as in :mod:`cosim.analog.models.dc_gearmotor`: while the rotor
turns it opposes the motion with F; at zero speed the rotor sticks unless |T| reaches F.
The direction of motion is a mode (``direction``: +1, -1, or 0 stuck) rather than the
sign of the speed inside the right-hand side, so the equations are smooth between events
and an error-controlled solver never steps across the friction's jump (with the sign
read from the speed, LSODA shrank its step to picoseconds at every reversal of the rotor:
a fifth of the stepper testbench's steps and 30 % of its plant time). The mode ends at
two located events: ``halt`` (the speed reaching zero: the rotor sticks or turns back,
by |T| against F) and ``release`` (a stuck rotor's |T| reaching F).

The Arduino Stepper sequence energises both phases: row k (0..3) of 1010, 0110, 0101,
1001 holds the rotor at N theta = 45 + 90 k electrical degrees. The output
``rotor_steps`` = (N theta - 45 deg) / 90 deg counts those positions, so a motor in step
with its driver shows rotor_steps equal to the commanded step count, and a lost step
appears as a difference of 4 (one whole electrical cycle) or more.

IN1, IN2 drive phase A through channel A and IN3, IN4 phase B through channel B; the
enable pins are jumpered high, as on the common L298N modules. Nonlinear: use an
adaptive solver, with :data:`RECOMMENDED_TOLERANCES` (the ones the testbench runs). It is
given no Jacobian on purpose: with one LSODA switched to its stiff method and ran slower.
The right-hand side is also given on lists of floats (:meth:`derivatives_held`), which the
Python DOPRI5 steps on without numpy, and in C (:meth:`native_kernel`, the same
expressions in ``cosim/analog/native/_dopri.c``), which the testbench's DOPRI5 runs when
the native library is built; this Python model stays the reference.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from cosim.analog.models.l298n_bridge import BridgeChannel
from cosim.analog.native import KERNEL_STEPPER, NativeKernel
from cosim.analog.plant import EventSpec, Parameter, Plant, Signal, parameter_table

HALT = "halt"
RELEASE = "release"
FULL_STEPS_PER_REV = 200

# Error tolerances an engineer can defend for this motor (the adaptive solver takes them
# unless told otherwise): relative 1e-7, and absolute floors of 1e-6 rad on the angle
# (3e-5 of a 1.8 degree step), 1e-5 rad/s on the speed (the rotor turns at up to ~30 rad/s;
# 1e-5 rad/s for 0.1 s is the angle's floor again) and 1 uA on the phase currents (0.33 A
# held). The previous defaults, 1e-8 and 1e-10 on every state, asked for 1e-10 A and took
# 1.8 times the steps. tests/analog/test_stepper_accuracy.py checks the trajectory against a
# tight solve_ivp of the same equations and events.
RECOMMENDED_TOLERANCES: dict[str, float | tuple[float, ...]] = {
    "rtol": 1e-7, "atol": (1e-6, 1e-5, 1e-6, 1e-6)}


class StepperMotor(Plant):
    """Two-phase hybrid stepper (1.8 deg/step) driven by an L298N in full steps."""

    states = (Signal("angle_rad", "rad", "rotor angle"),
              Signal("speed_rad_s", "rad/s", "rotor speed"),
              Signal("current_a_A", "A", "phase A current"),
              Signal("current_b_A", "A", "phase B current"))
    inputs = (Signal("in1", "1", "IN1 logic level"), Signal("in2", "1", "IN2 logic level"),
              Signal("in3", "1", "IN3 logic level"), Signal("in4", "1", "IN4 logic level"))
    outputs = (*states,
               Signal("rotor_steps", "1", "rotor position in full steps (driver's count)"),
               Signal("torque_N_m", "N*m", "electromagnetic plus detent torque"))
    parameters = parameter_table(
        Parameter("supply_V", 12.0, "V", "L298N motor supply"),
        Parameter("saturation_drop_V", 2.0, "V", "total drop of a conducting switch pair"),
        Parameter("resistance_ohm", 30.0, "ohm", "phase resistance"),
        Parameter("inductance_H", 0.048, "H", "phase inductance"),
        Parameter("torque_constant_N_m_A", 0.5, "N*m/A", "K: torque and back-EMF constant"),
        Parameter("detent_torque_N_m", 0.012, "N*m", "T_d: detent torque amplitude"),
        Parameter("inertia_kg_m2", 1.5e-5, "kg*m^2", "rotor plus load inertia"),
        Parameter("viscous_N_m_s", 1.0e-4, "N*m*s/rad", "viscous friction B"),
        Parameter("coulomb_friction_N_m", 0.01, "N*m", "dry friction"),
        Parameter("pole_pairs", 50.0, "1", "rotor teeth N: 4 N full steps a revolution"),
    )
    mode_attributes = ("direction",)
    solver_tolerances = RECOMMENDED_TOLERANCES
    _EVENTS = (EventSpec(HALT, direction=-1), EventSpec(RELEASE, direction=1))

    def __init__(self, **overrides: float) -> None:
        """Overrides by parameter name, in the units declared above."""
        super().__init__(**overrides)
        self.require_positive("supply_V", "resistance_ohm", "inductance_H",
                              "torque_constant_N_m_A", "inertia_kg_m2", "pole_pairs")
        p = self.param
        if p("coulomb_friction_N_m") < 0.0:
            raise ValueError("coulomb_friction_N_m must be >= 0")
        self.bridge = BridgeChannel(p("supply_V"), p("saturation_drop_V"))
        # Plain floats: derivatives runs several times per solver step.
        self._n = p("pole_pairs")
        self._k = p("torque_constant_N_m_A")
        self._r = p("resistance_ohm")
        self._inv_l = 1.0 / p("inductance_H")
        self._detent = p("detent_torque_N_m")
        self._inv_j = 1.0 / p("inertia_kg_m2")
        self._viscous = p("viscous_N_m_s")
        self._friction = p("coulomb_friction_N_m")
        self.step_angle_rad = 2.0 * math.pi / (4.0 * self._n)
        # The phase voltages of the last input vector: the inputs are held for many
        # derivative calls, so the bridge is evaluated once per change.
        self._inputs_key: list[float] = []
        self._phase_V = (0.0, 0.0)
        # derivatives' right-hand side for the last (input, mode), as derivatives_held.
        self._held_key: tuple[list[float], int] | None = None
        # native_kernel's kernels by (input bytes, mode): a full-step drive has a few.
        self._kernels: dict[tuple[bytes, int], NativeKernel] = {}
        # +1 or -1: turning that way (friction -F or +F); 0: stuck by dry friction.
        self.direction = self._direction_at_rest(0.0)
        self._held = self.derivatives_held(np.zeros(4))

    def initial_state(self) -> np.ndarray:
        """At rest on the position of sequence row 0 (N theta = 45 deg), no current."""
        return np.array([math.pi / 4.0 / self._n, 0.0, 0.0, 0.0])

    def torque_N_m(self, angle_rad: float, current_a_A: float, current_b_A: float) -> float:
        """Electromagnetic plus detent torque (N m) at an angle (rad) and phase currents."""
        electrical = self._n * angle_rad
        return (self._k * (current_b_A * math.cos(electrical) - current_a_A * math.sin(electrical))
                - self._detent * math.sin(4.0 * electrical))

    def _direction_at_rest(self, torque_N_m: float) -> int:
        """The mode of a rotor at zero speed: stuck while |T| < F, else turning with T.

        Without dry friction nothing sticks (and the sign is only a label then)."""
        if self._friction <= 0.0:
            return 1 if torque_N_m >= 0.0 else -1
        if abs(torque_N_m) < self._friction:
            return 0
        return 1 if torque_N_m > 0.0 else -1

    def direction_for(self, x: np.ndarray) -> int:
        """The mode that matches state ``x``: the sign of the speed, or the rest rule."""
        speed = float(x[1])
        if speed != 0.0:
            return 1 if speed > 0.0 else -1
        return self._direction_at_rest(self.torque_N_m(float(x[0]), float(x[2]), float(x[3])))

    def _phase_voltages(self, u: np.ndarray) -> tuple[float, float]:
        key = u.tolist()
        if key != self._inputs_key:
            in1, in2, in3, in4 = key
            self._phase_V = (self.bridge.driven_V(in1, in2), self.bridge.driven_V(in3, in4))
            self._inputs_key = key
        return self._phase_V

    def derivatives(self, t_s: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """[dtheta/dt (rad/s), dw/dt (rad/s^2), di_a/dt, di_b/dt (A/s)]."""
        key = (u.tolist(), self.direction)
        if key != self._held_key:
            self._held_key, self._held = key, self.derivatives_held(u)
        return np.array(self._held(t_s, x.tolist()))

    def derivatives_held(self, u: np.ndarray) -> Callable[[float, list[float]], list[float]]:
        """:meth:`derivatives` on lists of floats for input ``u`` and the present mode.

        The bridge voltages, the mode and the parameters are bound once, as locals: an
        adaptive solver calls this several times per step, and attribute look-ups were
        half of its cost."""
        v_a, v_b = self._phase_voltages(u)
        n, k, r, inv_l = self._n, self._k, self._r, self._inv_l
        inv_j = self._inv_j
        stuck = self.direction == 0
        detent, viscous = self._detent, self._viscous
        friction = self.direction * self._friction
        sin, cos = math.sin, math.cos

        def rates(t_s: float, x: list[float]) -> list[float]:
            angle, speed, i_a, i_b = x
            electrical = n * angle
            sin_e, cos_e = sin(electrical), cos(electrical)
            k_speed = k * speed
            di_a = (v_a - r * i_a + k_speed * sin_e) * inv_l
            di_b = (v_b - r * i_b - k_speed * cos_e) * inv_l
            if stuck:
                return [speed, 0.0, di_a, di_b]   # dry friction holds the rotor (speed 0)
            torque = k * (i_b * cos_e - i_a * sin_e) - detent * sin(4.0 * electrical)
            return [speed, (torque - viscous * speed - friction) * inv_j, di_a, di_b]

        return rates

    def native_kernel(self, u: np.ndarray) -> NativeKernel:
        """The C kernel of :meth:`derivatives_held` and :meth:`event_value` for input ``u``
        and the present mode; the order of the parameters is ``_dopri.c``'s S_* list."""
        key = (u.tobytes(), self.direction)
        kernel = self._kernels.get(key)
        if kernel is None:
            if len(self._kernels) >= 64:   # inputs other than logic levels: stay bounded
                self._kernels.clear()
            kernel = self._kernels[key] = self._native_kernel(u)
        return kernel

    def _native_kernel(self, u: np.ndarray) -> NativeKernel:
        v_a, v_b = self._phase_voltages(u)
        direction = self.direction
        return NativeKernel(KERNEL_STEPPER, (
            self._n, self._k, self._r, self._inv_l, self._detent, self._inv_j, self._viscous,
            direction * self._friction, v_a, v_b, 1.0 if direction == 0 else 0.0,
            float(direction), self._friction))

    def output(self, t_s: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """States, the rotor position in full steps, and the torque (N m)."""
        angle, speed, i_a, i_b = x.tolist()
        steps = (self._n * angle - math.pi / 4.0) / (math.pi / 2.0)
        return np.array([angle, speed, i_a, i_b, steps, self.torque_N_m(angle, i_a, i_b)])

    def events(self) -> tuple[EventSpec, ...]:
        """``halt``: the speed falls to zero; ``release``: a stuck rotor's |T| reaches F.
        None without dry friction, where the equations are smooth throughout."""
        return self._EVENTS if self._friction > 0.0 else ()

    def event_value(self, name: str, t_s: float, x: np.ndarray, u: np.ndarray) -> float:
        """``halt``: direction * speed (rad/s), falling to zero; ``release``: |T| - F
        (N m) while stuck, rising to zero. Each is a constant of the other mode."""
        direction = self.direction
        if name == HALT:
            return direction * float(x[1])
        if name == RELEASE:
            if direction != 0:
                return -self._friction
            return abs(self.torque_N_m(float(x[0]), float(x[2]), float(x[3]))) - self._friction
        return super().event_value(name, t_s, x, u)

    def on_event(self, name: str, t_s: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``halt``: an exact zero speed, then stuck or turning back by |T| against F;
        ``release``: turning with the torque."""
        state = np.array(x, dtype=float)
        if name == HALT:
            state[1] = 0.0
        self.direction = self.direction_for(state)
        if name == RELEASE and self.direction == 0:
            # Located on the far side of |T| = F, so |T| >= F up to rounding: it turns.
            torque = self.torque_N_m(float(state[0]), float(state[2]), float(state[3]))
            self.direction = 1 if torque >= 0.0 else -1
        return state

    def snapshot(self) -> object:
        """The mode (``direction``, an int: no deep copy needed); the adaptive solver takes
        one at every restart of its integration."""
        return {"direction": self.direction}

    def on_inputs(self, t_s: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Keeps the mode consistent with the state (also at reset); the state is unchanged."""
        self.direction = self.direction_for(x)
        return x


MODEL = StepperMotor
