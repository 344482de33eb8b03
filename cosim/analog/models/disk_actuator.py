"""A disk-drive head actuator: voice-coil motor, current amplifier and rotary arm.

Seed 000 §7.5 (Figures 7.16 and 7.17): the firmware's current command goes through a
transconductance amplifier (the motion-control circuit) into the voice coil; the torque
swings the arm about its pivot and moves the head across the tracks.

Input ``command_V`` is a DAC voltage. The amplifier maps it to a current reference

    i_cmd = current_full_scale_A * (command_V - command_zero_V) / command_zero_V

so with the defaults 1.65 V is 0 A, 3.3 V is +1 A and 0 V is -1 A: the DAC span *is* the
amplifier's current limit. The reference passes a first-order command filter
(``command_filter_hz``, the DAC reconstruction filter); the closed current loop then
follows it with bandwidth ``amplifier_bandwidth_hz`` as long as the H-bridge can supply
the voltage that takes. That voltage is

    v_req = L * w_bw * (i_ref - i) + R_tot * i + k_e * v,   R_tot = R_coil + 2 R_on + R_sense

(two bridge transistors conduct in series with the coil; k_e = Kt / r is the back-EMF per
head speed). When |v_req| would exceed the supply the bridge saturates at +/- supply and
the coil obeys L di/dt = +/- V_s - R_tot i - k_e v: a higher on-resistance or more back-EMF
at speed leaves less current. The three amplifier modes (linear, saturated high, saturated
low) are linear forms switched by located events, so the exact ZOH solver integrates the
plant (no per-step nonlinear integration). Leaving saturation has a hysteresis of
``DESATURATION_HYSTERESIS_V`` so that a mode switch never lands exactly on the next
mode's switching surface.

Mechanics, in head coordinates (x = r * theta along the arc, v = dx/dt):
    dv/dt = (r Kt / J) i - (b / J) v - (k_flex / J) x
with viscous pivot friction b and the flex cable's spring k_flex (its neutral at track 0).
Optional resonance modes (``resonance_hz`` > 0) add a lightly damped arm/suspension mode q
driven by the same torque, q'' + 2 zeta w_r q' + w_r^2 q = gain * (r Kt / J) i, seen at the
head: position = x + q.

Track pitch comes from ``track_density_per_in``; ``position_tracks`` is head position / pitch
(small-angle: the arc displacement r * theta stands for the radial one). The air bearing
limits the seek speed: each time |head velocity| rises past ``velocity_limit_m_s`` the
event ``overspeed`` fires and ``overspeed_count`` (mode state) counts it.

Constant terms (the 1.65 V command offset, the +/- supply in saturation) enter through the
state ``supply_V``, which never changes: it keeps every mode linear in (x, u) without an
extra input. The flex spring keeps the pivot from being a second pure integrator beside
it, which lets the ZOH solver use its eigen-decomposition route (k_flex = 0 still works,
through the slower expm route).

Default parameters: a plausible 3.5-inch drive (see ``PARAMETER_NOTES``).
"""

from __future__ import annotations

import math

import numpy as np

from cosim.analog.plant import (
    AffineEvent,
    EventSpec,
    LinearForm,
    Parameter,
    Plant,
    Signal,
    parameter_table,
)

METRES_PER_INCH = 0.0254
LINEAR, SATURATED_HIGH, SATURATED_LOW = 0, 1, -1
DESATURATION_HYSTERESIS_V = 1e-3

PARAMETER_NOTES = """\
track_density_per_in 50 000: the middle of the seed's 30 000-100 000 tracks per inch
  (pitch 508 nm; a 20 000-track seek moves the head 10.2 mm).
arm_radius_m 48 mm: pivot to head. The seed puts the outer track of a 3.5-inch drive at
  1.8 in (45.7 mm) radius; the pivot sits beside the disk, so the head sweeps an arc of
  about that radius from the outer to the inner tracks.
inertia_kg_m2 1.0e-5 and torque_constant_N_m_A 0.08: assumed, order of magnitude of a
  3.5-inch voice-coil actuator (E-block, arms, coil). Chosen so that the rated 1 A gives
  a = r Kt I / J = 384 m/s^2 (39 g) at the head, and a 20 000-track seek at the 1.3 m/s
  air-bearing limit takes D/v + v/a = 11.2 ms (time-optimal), in the 10-20 ms of
  Figure 7.17.
coil_resistance_ohm 8, coil_inductance_H 1 mH, on_resistance_ohm 0.5 (each of the two
  conducting bridge transistors), sense_resistance_ohm 0.25, supply_V 12 (the seed's
  motion-control circuit drives the coil from the drive's 12 V rail): R_tot = 9.25 ohm,
  so 1 A at the 1.3 m/s limit needs 9.25 V + k_e v = 11.4 V, just inside the supply; an
  on-resistance of 2 ohm (R_tot 12.25 ohm) no longer reaches 1 A, least of all at speed.
amplifier_bandwidth_hz 4 kHz, command_filter_hz 6 kHz: a current loop a few times above
  the servo's velocity-loop bandwidth (about 0.4 rad per mark at 24 kHz, 1.5 kHz); kept
  no faster because the ZOH solver samples event functions at a rate set by the fastest
  pole, and every sample costs wall time at each of the 24 000 syncs per second.
pivot_friction_N_m_s 1e-5, flex_stiffness_N_m_rad 4e-4 (1 Hz with J): small bias terms
  the track-following integrator removes.
velocity_limit_m_s 1.3: assumed air-bearing speed limit (the seed gives the reason, not
  a number).
"""


class DiskActuator(Plant):
    """The VCM actuator; input ``command_V`` (DAC volts), outputs position, speed, current."""

    base_states: tuple[Signal, ...] = (
        Signal("reference_A", "A", "current reference after the command filter"),
        Signal("current_A", "A", "coil current"),
        Signal("head_position_m", "m", "rigid-body head position along its arc from track 0"),
        Signal("head_velocity_m_s", "m/s", "rigid-body head velocity"),
        Signal("supply_V", "V", "bridge supply (constant; carries the constant terms)"),
    )
    states = base_states
    inputs = (Signal("command_V", "V", "DAC voltage commanding current; command_zero_V = 0 A"),)
    outputs = (
        Signal("position_tracks", "", "head position in tracks (resonance included)"),
        Signal("velocity_m_s", "m/s", "head velocity (resonance included)"),
        Signal("current_A", "A", "coil current"),
        Signal("command_A", "A", "current the DAC voltage commands"),
        Signal("bridge_voltage_V", "V", "voltage the H-bridge applies (coil + drivers)"),
        Signal("amplifier_mode", "", "0 linear, +1 saturated high, -1 saturated low"),
    )
    parameters = parameter_table(
        Parameter("track_density_per_in", 50_000.0, "1/in", "tracks per inch"),
        Parameter("arm_radius_m", 0.048, "m", "pivot to head"),
        Parameter("inertia_kg_m2", 1.0e-5, "kg*m^2", "actuator moment of inertia"),
        Parameter("torque_constant_N_m_A", 0.08, "N*m/A", "VCM torque constant (= back-EMF)"),
        Parameter("pivot_friction_N_m_s", 1.0e-5, "N*m*s/rad", "viscous pivot friction"),
        Parameter("flex_stiffness_N_m_rad", 4.0e-4, "N*m/rad", "flex cable spring"),
        Parameter("coil_resistance_ohm", 8.0, "ohm", "voice-coil resistance"),
        Parameter("coil_inductance_H", 1.0e-3, "H", "voice-coil inductance"),
        Parameter("on_resistance_ohm", 0.5, "ohm", "each conducting bridge transistor"),
        Parameter("sense_resistance_ohm", 0.25, "ohm", "current-sense resistor"),
        Parameter("supply_V", 12.0, "V", "H-bridge supply"),
        Parameter("current_full_scale_A", 1.0, "A", "current at a full-scale command"),
        Parameter("command_zero_V", 1.65, "V", "command voltage for zero current"),
        Parameter("amplifier_bandwidth_hz", 4000.0, "Hz", "closed current-loop bandwidth"),
        Parameter("command_filter_hz", 6000.0, "Hz", "command (reconstruction) filter"),
        Parameter("velocity_limit_m_s", 1.3, "m/s", "air-bearing head speed limit"),
        Parameter("resonance_hz", 0.0, "Hz", "arm resonance frequency; 0 = none"),
        Parameter("resonance_damping", 0.02, "", "resonance damping ratio"),
        Parameter("resonance_gain", 0.3, "", "resonance modal gain (head / rigid body)"),
        Parameter("initial_track", 0.0, "", "head position at t = 0, tracks"),
    )
    mode_attributes = ("mode", "overspeed_count", "saturation_count")
    outputs_linear = True  # output() is the mode's C x + D u

    def __init__(self, **overrides: float) -> None:
        """Overrides by name, in the declared units (see ``parameters``)."""
        super().__init__(**overrides)
        self.require_positive("track_density_per_in", "arm_radius_m", "inertia_kg_m2",
                              "torque_constant_N_m_A", "coil_resistance_ohm",
                              "coil_inductance_H", "supply_V", "current_full_scale_A",
                              "command_zero_V", "amplifier_bandwidth_hz", "command_filter_hz",
                              "velocity_limit_m_s")
        if self.param("resonance_hz") < 0.0:
            self.require_positive("resonance_hz")
        self.resonant = self.param("resonance_hz") > 0.0 and self.param("resonance_gain") != 0
        if self.resonant:
            self.states = (*self.base_states,
                           Signal("resonance_m", "m", "resonance-mode head displacement"),
                           Signal("resonance_velocity_m_s", "m/s", "its rate"))
        self.pitch_m = METRES_PER_INCH / self.param("track_density_per_in")
        self.resistance_total_ohm = (self.param("coil_resistance_ohm")
                                     + 2.0 * self.param("on_resistance_ohm")
                                     + self.param("sense_resistance_ohm"))
        self.back_emf_V_per_m_s = (self.param("torque_constant_N_m_A")
                                   / self.param("arm_radius_m"))
        self.accel_per_A = (self.param("arm_radius_m") * self.param("torque_constant_N_m_A")
                            / self.param("inertia_kg_m2"))
        self._bandwidth_rad_s = 2.0 * math.pi * self.param("amplifier_bandwidth_hz")
        self._inductance_H = self.param("coil_inductance_H")
        self._supply_V = self.param("supply_V")
        self._vlimit = self.param("velocity_limit_m_s")
        self._forms = {mode: self._build_form(mode)
                       for mode in (LINEAR, SATURATED_HIGH, SATURATED_LOW)}
        # [C D] per mode: the outputs in one product (each sync records all six).
        self._output_matrices = {mode: np.hstack((form.C, form.D))
                                 for mode, form in self._forms.items()}
        self._affine = self._build_event_forms()
        overspeed = EventSpec("overspeed", +1, self._affine["overspeed"])
        self._events = {
            mode: (EventSpec(name, direction, self._affine[name]), overspeed)
            for mode, name, direction in ((LINEAR, "saturate", +1),
                                          (SATURATED_HIGH, "desaturate_high", -1),
                                          (SATURATED_LOW, "desaturate_low", +1))
        }
        self._reset_modes()

    # --- construction ----------------------------------------------------------------

    def _build_form(self, mode: int) -> LinearForm:
        n = len(self.states)
        a = np.zeros((n, n))
        b = np.zeros((n, 1))
        filter_rad_s = 2.0 * math.pi * self.param("command_filter_hz")
        gain_A_V = self.param("current_full_scale_A") / self.param("command_zero_V")
        # i_cmd = gain (u - zero); the zero is supply_V scaled, a constant.
        zero_per_supply = self.param("command_zero_V") / self._supply_V
        a[0, 0] = -filter_rad_s
        a[0, 4] = -filter_rad_s * gain_A_V * zero_per_supply
        b[0, 0] = filter_rad_s * gain_A_V
        inductance = self._inductance_H
        if mode == LINEAR:
            a[1, 0], a[1, 1] = self._bandwidth_rad_s, -self._bandwidth_rad_s
        else:
            a[1, 1] = -self.resistance_total_ohm / inductance
            a[1, 3] = -self.back_emf_V_per_m_s / inductance
            a[1, 4] = mode / inductance
        inertia = self.param("inertia_kg_m2")
        a[2, 3] = 1.0
        a[3, 1] = self.accel_per_A
        a[3, 2] = -self.param("flex_stiffness_N_m_rad") / inertia
        a[3, 3] = -self.param("pivot_friction_N_m_s") / inertia
        c = np.zeros((len(self.outputs), n))
        d = np.zeros((len(self.outputs), 1))
        c[0, 2] = 1.0 / self.pitch_m
        c[1, 3] = 1.0
        c[2, 1] = 1.0
        c[3, 4] = -gain_A_V * zero_per_supply
        d[3, 0] = gain_A_V
        if mode == LINEAR:
            c[4, :] = self._required_voltage_row(n)
        else:
            c[4, 4] = float(mode)
            c[5, 4] = mode / self._supply_V
        if self.resonant:
            w_r = 2.0 * math.pi * self.param("resonance_hz")
            a[5, 6] = 1.0
            a[6, 5] = -w_r * w_r
            a[6, 6] = -2.0 * self.param("resonance_damping") * w_r
            a[6, 1] = self.param("resonance_gain") * self.accel_per_A
            c[0, 5] = 1.0 / self.pitch_m
            c[1, 6] = 1.0
        return LinearForm(A=a, B=b, C=c, D=d)

    def _required_voltage_row(self, n: int) -> np.ndarray:
        row = np.zeros(n)
        row[0] = self._inductance_H * self._bandwidth_rad_s
        row[1] = self.resistance_total_ohm - self._inductance_H * self._bandwidth_rad_s
        row[3] = self.back_emf_V_per_m_s
        return row

    def _build_event_forms(self) -> dict[str, AffineEvent]:
        """Every event function as an AffineEvent (see ``event_value``), by name.

        They are affine in the state (|.| is the larger of two affine rows), which lets the
        ZOH solver evaluate them at its samples in one compiled function.
        """
        n = len(self.states)
        v_req = self._required_voltage_row(n)
        supply = np.zeros(n)
        supply[4] = 1.0
        speed = np.zeros(n)
        speed[3] = 1.0
        if self.resonant:
            speed[6] = 1.0
        return {
            "saturate": AffineEvent(C=[v_req - supply, -v_req - supply]),
            "desaturate_high": AffineEvent(C=[v_req - supply], e=DESATURATION_HYSTERESIS_V),
            "desaturate_low": AffineEvent(C=[v_req + supply], e=-DESATURATION_HYSTERESIS_V),
            "overspeed": AffineEvent(C=[speed, -speed], e=-self._vlimit),
        }

    def _reset_modes(self) -> None:
        self.mode = LINEAR
        self.overspeed_count = 0
        self.saturation_count = 0

    # --- the Plant API ---------------------------------------------------------------

    def initial_state(self) -> np.ndarray:
        """At rest at ``initial_track``, supply charged; also resets the mode state."""
        self._reset_modes()
        x = np.zeros(len(self.states))
        x[2] = self.param("initial_track") * self.pitch_m
        x[4] = self._supply_V
        return x

    def linear(self) -> LinearForm:
        """The (A, B, C, D) of the current amplifier mode."""
        return self._forms[self.mode]

    def output(self, t_s: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """C x + D u of the current mode (units of ``outputs``)."""
        return self._output_matrices[self.mode].dot(np.concatenate((x, u)))

    def derivatives(self, t_s: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """dx/dt in the current mode (state units per second)."""
        form = self._forms[self.mode]
        return form.A @ x + form.B @ u

    def events(self) -> tuple[EventSpec, ...]:
        """The switching surfaces of the current mode, and ``overspeed``."""
        return self._events[self.mode]

    def required_voltage_V(self, x: np.ndarray) -> float:
        """The bridge voltage (V) the linear current loop needs in state ``x``."""
        # Summed like the saturation events' rows, so its sign agrees with theirs.
        lw = self._inductance_H * self._bandwidth_rad_s
        return (lw * float(x[0]) + (self.resistance_total_ohm - lw) * float(x[1])
                + self.back_emf_V_per_m_s * float(x[3]))

    def head_velocity_m_s(self, x: np.ndarray) -> float:
        """Head velocity (m/s): rigid body plus resonance."""
        return float(x[3]) + (float(x[6]) if self.resonant else 0.0)

    def event_value(self, name: str, t_s: float, x: np.ndarray, u: np.ndarray) -> float:
        """Volts past a saturation surface, or m/s past the speed limit.

        ``saturate`` (linear mode, rising): |v_req| - supply; ``desaturate_high``/``_low``
        (saturated modes): v_req -/+ supply with the hysteresis; ``overspeed`` (rising):
        |head velocity| - velocity_limit_m_s.  Each is its AffineEvent's value.
        """
        form = self._affine.get(name)
        if form is None:
            return super().event_value(name, t_s, x, u)
        return form.value(x, u)

    def on_event(self, name: str, t_s: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Switches the amplifier mode or counts an overspeed; the state is continuous."""
        if name == "overspeed":
            self.overspeed_count += 1
        elif name == "saturate":
            self.mode = SATURATED_HIGH if self.required_voltage_V(x) > 0.0 else SATURATED_LOW
            self.saturation_count += 1
        else:
            self.mode = LINEAR
        return x

    # --- figures of merit ----------------------------------------------------------

    def acceleration_limit_m_s2(self) -> float:
        """Head acceleration (m/s²) at the rated current: r Kt I_full_scale / J."""
        return self.accel_per_A * self.param("current_full_scale_A")

    def tracks(self, metres: float) -> float:
        """A head displacement (m) in tracks."""
        return metres / self.pitch_m

    def time_optimal_seek_s(self, distance_tracks: float) -> float:
        """The bang-bang lower bound (s) for a seek of ``distance_tracks``.

        With acceleration limit a and speed limit v: D/v + v/a when D >= v²/a (accelerate,
        coast at v, decelerate), else 2 sqrt(D/a) (accelerate half way, decelerate).
        """
        distance_m = abs(distance_tracks) * self.pitch_m
        a = self.acceleration_limit_m_s2()
        v = self._vlimit
        if distance_m >= v * v / a:
            return distance_m / v + v / a
        return 2.0 * math.sqrt(distance_m / a)


MODEL = DiskActuator


def time_optimal_seek_s(distance_tracks: float, **parameters: float) -> float:
    """The time-optimal seek bound (s) of a DiskActuator built with ``parameters``."""
    return DiskActuator(**parameters).time_optimal_seek_s(distance_tracks)
