"""Series RLC low-pass: a second-order electrical plant with its output in volts."""

from __future__ import annotations

import numpy as np

from cosim.analog.plant import LinearForm, Parameter, Plant, Signal, parameter_table


class RlcLowPass(Plant):
    """v_in drives R and L in series into C; the output is the capacitor voltage.

    L·di/dt = v_in - R·i - v_C and C·dv_C/dt = i. The defaults resonate near 500 Hz with
    a damping ratio of about 0.3, a loop a 10 kHz controller can regulate.
    """

    states = (Signal("current_A", "A", "inductor current"),
              Signal("v_out", "V", "capacitor voltage"))
    inputs = (Signal("v_in", "V", "drive voltage"),)
    outputs = (Signal("v_out", "V", "capacitor voltage"),)
    parameters = parameter_table(
        Parameter("resistance_ohm", 20.0, "ohm", "series resistance"),
        Parameter("inductance_H", 10e-3, "H", "series inductance"),
        Parameter("capacitance_F", 10e-6, "F", "output capacitance"),
    )

    def __init__(self, **overrides: float) -> None:
        """Overrides: ``resistance_ohm`` (ohm), ``inductance_H`` (H), ``capacitance_F`` (F)."""
        super().__init__(**overrides)
        self.require_positive("resistance_ohm", "inductance_H", "capacitance_F")
        r, inductance, c = (self.param(n) for n in ("resistance_ohm", "inductance_H",
                                                    "capacitance_F"))
        self._linear = LinearForm(
            A=np.array([[-r / inductance, -1.0 / inductance], [1.0 / c, 0.0]]),
            B=np.array([[1.0 / inductance], [0.0]]),
            C=np.array([[0.0, 1.0]]), D=np.zeros((1, 1)))

    def linear(self) -> LinearForm:
        """The state-space form above."""
        return self._linear

    def output(self, t_s: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The capacitor voltage (V): C x, D being zero."""
        return self._linear.C.dot(x)

    def derivatives(self, t_s: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """(di/dt in A/s, dv_C/dt in V/s)."""
        return self._linear.A @ x + self._linear.B @ u


MODEL = RlcLowPass  # what a testbench names as model = "rlc_lowpass"
