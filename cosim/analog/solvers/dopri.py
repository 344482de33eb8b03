"""Dormand-Prince 5(4) on plain Python floats: scipy's RK45, without numpy per stage.

The method, its tableau (read from ``scipy.integrate.RK45``), its error norm and its
step-size rule are those of scipy's RK45. What differs is the cost: a small plant (the
stepper's four states) spends most of an RK45 step in numpy calls on four-element
arrays, and a few microseconds of Python per stage on lists of floats are several times
cheaper. A plant may offer its right-hand side on lists (:class:`ListDerivatives`), with
its input and modes bound once per integration; otherwise each stage converts.

Two choices of its own, both for a co-simulation that restarts the integration at every
input change and every event:

- ``first_step_s`` starts a new integration at a given step size (the caller passes the
  step size the previous integration had reached) instead of estimating one from
  scratch; error control rejects it if it is too large for the new input.
- A step shortened to land on ``t_bound`` does not shrink the next proposal: the step
  size error control had proposed stays the proposal after it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np
from scipy.integrate import RK45

from cosim.analog.plant import compile_generated

ListRhs = Callable[[float, list[float]], list[float]]
"""(t_s, state as a list of floats) -> derivatives as a list of floats."""

_C: list[float] = RK45.C.tolist()
_A: list[list[float]] = [row[:i] for i, row in enumerate(RK45.A.tolist())]
_B: list[float] = RK45.B.tolist()
_E: list[float] = RK45.E.tolist()
_P: list[list[float]] = RK45.P.tolist()
_SAFETY, _MIN_FACTOR, _MAX_FACTOR = 0.9, 0.2, 10.0
_ERROR_EXPONENT = -1.0 / 5.0      # the embedded estimate is of order 4


@runtime_checkable
class ListDerivatives(Protocol):
    """A plant that gives its right-hand side on lists of floats for a held input."""

    def derivatives_held(self, u: np.ndarray) -> ListRhs:
        """``(t_s, x) -> derivatives(t_s, np.array(x), u)`` as lists, for input ``u`` and
        the plant's present modes: the caller starts a new one when either changes."""
        ...


class DenseStep:
    """The quartic interpolant of one accepted step: state (array) at a time (s)."""

    def __init__(self, t_old_s: float, h_s: float, y_old: list[float],
                 q: list[list[float]]) -> None:
        self._t_old_s, self._h_s, self._y_old, self._q = t_old_s, h_s, y_old, q

    def __call__(self, t_s: float) -> np.ndarray:
        x = (t_s - self._t_old_s) / self._h_s
        hx = self._h_s * x
        return np.array([y + hx * (q0 + x * (q1 + x * (q2 + x * q3)))
                         for y, (q0, q1, q2, q3) in zip(self._y_old, self._q, strict=True)])


class Dopri5:
    """One integration from ``t0_s`` towards ``t_bound`` (s), stepped by :meth:`step`.

    The interface is the part of ``scipy.integrate.OdeSolver`` the adaptive solver uses:
    ``status`` ("running", "finished", "failed"), ``t``, ``y`` (an array), ``t_bound``,
    ``step()`` and ``dense_output()`` for the last step. ``h_abs`` is the step size (s)
    the next step will try.
    """

    def __init__(self, fun: ListRhs, t0_s: float, y0: np.ndarray, t_bound: float, *,
                 rtol: float, atol: float | np.ndarray | tuple[float, ...] | list[float],
                 max_step: float = math.inf, first_step_s: float | None = None) -> None:
        self._fun = fun
        self.t = float(t0_s)
        self._y: list[float] = [float(v) for v in y0]
        self.y = np.array(self._y)
        self.t_bound = float(t_bound)
        self.status = "running" if self.t_bound > self.t else "finished"
        n = len(self._y)
        self._rtol = float(rtol)
        self._atol: list[float] = [float(atol)] * n if isinstance(atol, float | int) \
            else [float(a) for a in atol]
        if len(self._atol) != n:
            raise ValueError(f"atol has {len(self._atol)} values for {n} states")
        self._max_step = float(max_step)
        self._dp_step = _step_function(n)
        self._f = fun(self.t, self._y)
        self._last: tuple[float, float, list[float], list[list[float]]] | None = None  # t, h, y, k
        if first_step_s is None or not first_step_s > 0.0:
            first_step_s = self._initial_step()
        self.h_abs = min(first_step_s, self._max_step)

    def _initial_step(self) -> float:
        """Hairer, Norsett and Wanner's estimate (as scipy's select_initial_step)."""
        y, f, t = self._y, self._f, self.t
        scale = [a + abs(v) * self._rtol for a, v in zip(self._atol, y, strict=True)]
        d0 = _rms([v / s for v, s in zip(y, scale, strict=True)])
        d1 = _rms([v / s for v, s in zip(f, scale, strict=True)])
        h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
        h0 = min(h0, self.t_bound - t)
        y1 = [v + h0 * d for v, d in zip(y, f, strict=True)]
        f1 = self._fun(t + h0, y1)
        d2 = _rms([(b - a) / s for a, b, s in zip(f, f1, scale, strict=True)]) / h0
        if d1 <= 1e-15 and d2 <= 1e-15:
            h1 = max(1e-6, h0 * 1e-3)
        else:
            h1 = (0.01 / max(d1, d2)) ** (1.0 / 5.0)
        return min(100.0 * h0, h1, self.t_bound - t)

    def step(self) -> str | None:
        """One accepted step (or a failure); a message when it failed."""
        t, y, fun = self.t, self._y, self._fun
        min_step = 10.0 * abs(math.nextafter(t, math.inf) - t)
        h_abs = min(max(self.h_abs, min_step), self._max_step)
        rejected = False
        while True:
            if h_abs < min_step:
                self.status = "failed"
                return "Required step size is less than spacing between numbers."
            t_new = t + h_abs
            clipped = t_new > self.t_bound
            if clipped:
                t_new = self.t_bound
            h = t_new - t
            y_new, k, mean_square = self._dp_step(fun, t, y, self._f, h, self._atol,
                                                   self._rtol)
            f_new = k[6]
            error = math.sqrt(mean_square)
            if error < 1.0:
                factor = _MAX_FACTOR if error == 0.0 else min(
                    _MAX_FACTOR, _SAFETY * error ** _ERROR_EXPONENT)
                if rejected:
                    factor = min(1.0, factor)
                next_h = abs(h) * factor
                # A step cut short by t_bound says nothing against the step proposed.
                self.h_abs = max(next_h, h_abs) if clipped and not rejected else next_h
                break
            h_abs = abs(h) * max(_MIN_FACTOR, _SAFETY * error ** _ERROR_EXPONENT)
            rejected = True
        self._last = (t, h, y, k)
        self.t, self._y, self._f = t_new, y_new, f_new
        self.y = np.array(y_new)
        if t_new >= self.t_bound:
            self.status = "finished"
        return None

    def dense_output(self) -> DenseStep:
        """The interpolant of the last step."""
        assert self._last is not None, "no step taken yet"
        t_old, h, y_old, k = self._last
        return DenseStep(t_old, h, y_old, _interpolant_function(len(y_old))(k))


_StepFunction = Callable[[ListRhs, float, list[float], list[float], float, list[float], float],
                         tuple[list[float], list[list[float]], float]]
_STEP_FUNCTIONS: dict[int, _StepFunction] = {}


def _step_function(n: int) -> _StepFunction:
    """``(fun, t, y, f, h, atol, rtol) -> (y_new, stages, mean squared scaled error)`` for
    ``n`` states, generated with every state and coefficient written out: loops over the
    tableau and the states cost three times the arithmetic on a four-state plant."""
    function = _STEP_FUNCTIONS.get(n)
    if function is None:
        function = _STEP_FUNCTIONS[n] = compile_generated(_step_source(n), "dp_step")
    return function


_INTERPOLANT_FUNCTIONS: dict[int, Callable[[list[list[float]]], list[list[float]]]] = {}


def _interpolant_function(n: int) -> Callable[[list[list[float]]], list[list[float]]]:
    """``stages -> Q``, the quartic's coefficients per state (``K^T P``), written out."""
    function = _INTERPOLANT_FUNCTIONS.get(n)
    if function is None:
        rows = []
        for i in range(n):
            columns = [" + ".join(f"{p[m]!r} * k[{j}][{i}]" for j, p in enumerate(_P)
                                  if p[m] != 0.0) for m in range(4)]
            rows.append(f"[{', '.join(columns)}]")
        source = f"def interpolant(k):\n    return [{', '.join(rows)}]\n"
        function = _INTERPOLANT_FUNCTIONS[n] = compile_generated(source, "interpolant")
    return function


def _step_source(n: int) -> str:
    states = range(n)

    def unpack(names: str, values: str) -> str:
        return f"    {', '.join(f'{names}{i}' for i in states)}, = {values}"

    def combination(weights: list[float], stage_names: list[str], i: int) -> str:
        return " + ".join(f"{w!r} * {name}{i}" for w, name in zip(weights, stage_names,
                                                                  strict=True) if w != 0.0)

    stage = ["a", "b", "c", "d", "e", "g"]
    lines = ["def dp_step(fun, t, y, f, h, atol, rtol):", unpack("y", "y"), unpack("a", "f"),
             unpack("tol", "atol")]
    for s in range(1, 6):
        point = ", ".join(f"y{i} + h * ({combination(_A[s], stage[:s], i)})" for i in states)
        lines += [f"    k{s} = fun(t + {_C[s]!r} * h, [{point}])", unpack(stage[s], f"k{s}")]
    new = ", ".join(f"y{i} + h * ({combination(_B, stage, i)})" for i in states)
    lines += [f"    y_new = [{new}]", unpack("n", "y_new"), "    k6 = fun(t + h, y_new)",
              unpack("z", "k6")]
    # |v| as max(v, -v): generated code sees no builtins but max.
    terms = [f"(h * ({combination(_E, [*stage, 'z'], i)}) / (tol{i} + rtol * "
             f"max(y{i}, -y{i}, n{i}, -n{i}))) ** 2" for i in states]
    lines.append(f"    return y_new, [f, k1, k2, k3, k4, k5, k6], ({' + '.join(terms)}) / {n}")
    return "\n".join(lines) + "\n"


def _rms(values: list[float]) -> float:
    return math.sqrt(sum(v * v for v in values) / len(values))
