"""The plant API: an analog model the solvers integrate between firmware events.

A plant declares its signals (states, inputs, outputs, all with units), its parameters
with defaults, its continuous dynamics and, optionally, the discontinuities (events) the
solver must locate.  Time is always in seconds; every array is a 1-D float vector ordered
like the matching signal tuple.
"""

from __future__ import annotations

import abc
import copy
import functools
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike


class PlantParameterError(ValueError):
    """A parameter name is unknown to the plant, or its value is unusable."""


class UnknownNameError(KeyError):
    """A state, input, output or event name is unknown to the plant."""

    def __str__(self) -> str:
        # KeyError quotes its argument; this message is meant to be read as written.
        return str(self.args[0])


@dataclass(frozen=True)
class Signal:
    """A named state, input or output, with its unit (``"V"``, ``"m/s"``)."""

    name: str
    unit: str
    description: str = ""


@dataclass(frozen=True)
class Parameter:
    """A named constant of a plant, in ``unit``."""

    name: str
    value: float
    unit: str
    description: str = ""


AffineValues = Callable[[Sequence[float], Sequence[float]], list[float]]
"""Event values (one per AffineEvent) from the state and input as lists of floats."""


def _term_source(coefficient: float, operand: str | None, first: bool) -> str:
    """``coefficient * operand`` (``operand`` None: the constant) as a term of a sum."""
    magnitude = repr(abs(coefficient))
    if operand is None:
        product = magnitude
    else:
        product = operand if abs(coefficient) == 1.0 else f"{magnitude}*{operand}"
    # a - (c*x) and a + ((-c)*x) round identically, so the sign can move to the operator.
    if first:
        return f"-{product}" if coefficient < 0.0 else product
    return f" - {product}" if coefficient < 0.0 else f" + {product}"


def _row_source(c_row: np.ndarray, d_row: np.ndarray, offset: float) -> str:
    terms: list[str] = []
    for name, coefficients in (("x", c_row), ("u", d_row)):
        for index, coefficient in enumerate(coefficients.tolist()):
            # A zero coefficient adds an exact zero: skipping it changes no value.
            if coefficient != 0.0:
                terms.append(_term_source(coefficient, f"{name}[{index}]", not terms))
    if offset != 0.0 or not terms:
        terms.append(_term_source(offset, None, not terms))
    return "".join(terms)


@functools.lru_cache(maxsize=256)
def compile_generated(source: str, name: str) -> Callable[..., Any]:
    """The function ``name`` defined by generated ``source``, which may use only ``max``.

    For straight-line float arithmetic built from AffineEvent expressions: the source holds
    float literals, operators and local names, nothing from outside.  Kept per source, as
    compiling costs about 0.1 ms and every run of a testbench builds the same plant again.
    """
    namespace: dict[str, Any] = {}
    exec(compile(source, f"<generated {name}>", "exec"), {"__builtins__": {}, "max": max},
         namespace)
    function: Callable[..., Any] = namespace[name]
    return function


def compile_affine_values(forms: Sequence[AffineEvent]) -> AffineValues:
    """One function computing every form's value (each form's ``expression``).

    A loop over coefficient tuples would do the same arithmetic about three times slower;
    numpy on vectors this short is slower still, and its summation order may vary with
    the array's memory layout, so equal states would not always give equal values.
    """
    source = f"def values(x, u):\n    return [{', '.join(f.expression for f in forms)}]\n"
    function: AffineValues = compile_generated(source, "values")
    return function


class AffineEvent:
    """An event function affine in the state and input, or the largest of a few such:

        g(x, u) = max over rows k of (C[k] · x + D[k] · u + e[k])

    One row is a switching surface (a required voltage minus the supply); two rows make an
    absolute value, |c · x| - e = max(c · x - e, -c · x - e).  ``C`` (rows x states) and
    ``D`` (rows x inputs, or None for no input terms) are in the event's unit per state or
    input unit, ``e`` (one per row, or one for all) in the event's unit.  The arrays are
    stored read-only: like a LinearForm, a form never changes after it is built.

    A solver that knows the form can evaluate the event without calling the plant (the ZOH
    solver does, at every sample), so ``Plant.event_value`` must return ``value(x, u)``,
    which is the same arithmetic bit for bit.  Only time-invariant functions qualify.
    """

    def __init__(self, C: ArrayLike, D: ArrayLike | None = None, e: ArrayLike = 0.0) -> None:
        c = np.array(C, dtype=float, ndmin=2)
        rows = c.shape[0]
        d = np.zeros((rows, 0)) if D is None else np.array(D, dtype=float, ndmin=2)
        if c.ndim != 2 or d.ndim != 2 or d.shape[0] != rows:
            raise ValueError(f"inconsistent shapes C{c.shape} D{d.shape}")
        offsets = np.array(e, dtype=float)
        if offsets.shape not in ((), (rows,)):
            raise ValueError(f"e has shape {offsets.shape}, expected () or ({rows},)")
        offsets = np.broadcast_to(offsets, (rows,)).copy()
        if not all(np.all(np.isfinite(array)) for array in (c, d, offsets)):
            raise ValueError("affine event coefficients must be finite")
        for array in (c, d, offsets):
            array.setflags(write=False)
        self.C: np.ndarray = c
        self.D: np.ndarray = d
        self.e: np.ndarray = offsets
        rows_source = [_row_source(c[k], d[k], float(offsets[k])) for k in range(rows)]
        self.expression = rows_source[0] if rows == 1 else f"max({', '.join(rows_source)})"
        """g as a Python expression in ``x[i]`` and ``u[j]`` (floats): the coefficients as
        literals (``repr`` round-trips a float exactly), each row summed left to right
        (state terms in index order, input terms, the offset).  Every evaluation of the
        form (``value``, a solver's compiled scan) is this expression, so all agree."""
        # Compiled on first use: building a plant should not pay for every mode's events.
        self._values: AffineValues | None = None

    def value(self, x: Sequence[float] | np.ndarray, u: Sequence[float] | np.ndarray) -> float:
        """g at state ``x`` and input ``u`` (the event's unit)."""
        values = self._values
        if values is None:
            values = self._values = compile_affine_values([self])
        xs = x.tolist() if isinstance(x, np.ndarray) else x
        us = u.tolist() if isinstance(u, np.ndarray) else u
        return values(xs, us)[0]


@dataclass(frozen=True)
class EventSpec:
    """A discontinuity located by the solver: fires when ``event_value`` crosses zero.

    ``direction`` is +1 for rising crossings only, -1 for falling only, 0 for both.
    After the crossing the solver calls ``Plant.on_event``, which returns the new state
    and may switch the plant's discrete mode.  ``affine`` optionally declares the event
    function's closed form (see AffineEvent); it takes no part in comparisons.
    """

    name: str
    direction: int = 0
    affine: AffineEvent | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        if self.direction not in (-1, 0, 1):
            raise ValueError(f"event {self.name!r}: direction must be -1, 0 or +1, "
                             f"not {self.direction!r}")


@dataclass(frozen=True, eq=False)
class LinearForm:
    """Matrices of dx/dt = A x + B u, y = C x + D u (SI units of the plant's signals).

    The arrays are stored read-only: solvers cache discretisations per form, so a form
    must never change after it is built.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    def __post_init__(self) -> None:
        arrays = [np.array(m, dtype=float, ndmin=2) for m in (self.A, self.B, self.C, self.D)]
        a, b, c, d = arrays
        n = a.shape[0]
        if a.shape != (n, n):
            raise ValueError(f"A must be square, got shape {a.shape}")
        if b.shape[0] != n or c.shape[1] != n or d.shape != (c.shape[0], b.shape[1]):
            raise ValueError(f"inconsistent shapes A{a.shape} B{b.shape} C{c.shape} D{d.shape}")
        for name, array in zip("ABCD", arrays, strict=True):
            array.setflags(write=False)
            object.__setattr__(self, name, array)

    def __iter__(self) -> Iterator[np.ndarray]:
        """Unpacks as ``A, B, C, D = form``."""
        return iter((self.A, self.B, self.C, self.D))


def parameter_table(*parameters: Parameter) -> dict[str, Parameter]:
    """The ``parameters`` mapping a plant class declares: name -> Parameter, no duplicates."""
    table: dict[str, Parameter] = {}
    for parameter in parameters:
        if parameter.name in table:
            raise ValueError(f"parameter {parameter.name!r} declared twice")
        table[parameter.name] = parameter
    return table


def _names(signals: tuple[Signal, ...]) -> str:
    return ", ".join(s.name for s in signals) or "(none)"


class Plant(abc.ABC):
    """An analog model: continuous states, held inputs, outputs and located events.

    Subclasses declare ``states``, ``inputs``, ``outputs`` (tuples of Signal) and
    ``parameters`` (built with ``parameter_table``) as class attributes, and implement
    ``derivatives``.  Linear plants also return their matrices from ``linear()``; they
    should build the LinearForm once and return that same object, because solvers keep
    their discretisation for as long as ``linear()`` returns the identical object.

    Discrete state (mode flags switched by ``on_event``) lives in instance attributes
    listed in ``mode_attributes`` so that the default ``snapshot``/``restore`` save it.

    ``solver_tolerances`` may recommend an adaptive solver's ``rtol`` and ``atol`` (in
    state units, one value or one per state); a solver given its own tolerances uses them.

    ``outputs_linear`` declares that ``output`` is C x + D u of ``linear()`` in every mode,
    so a solver may compute the outputs with the state (the native ZOH step does).
    """

    states: tuple[Signal, ...] = ()
    inputs: tuple[Signal, ...] = ()
    outputs: tuple[Signal, ...] = ()
    parameters: dict[str, Parameter]
    mode_attributes: tuple[str, ...] = ()
    outputs_linear: bool = False
    solver_tolerances: Mapping[str, float | tuple[float, ...]] | None = None

    def __init__(self, **overrides: float) -> None:
        """Copies the class defaults, replacing those named in ``overrides`` (their units)."""
        cls = type(self)
        if not cls.states:
            raise TypeError(f"{cls.__name__} declares no states")
        defaults = getattr(cls, "parameters", {})
        unknown = sorted(set(overrides) - set(defaults))
        if unknown:
            raise PlantParameterError(self._unknown_parameter_message(unknown[0], defaults))
        table: dict[str, Parameter] = {}
        for name, parameter in defaults.items():
            if name in overrides:
                value = float(overrides[name])
                if not math.isfinite(value):
                    raise PlantParameterError(
                        f"{cls.__name__}: parameter {name!r} must be finite, got {value!r}")
                parameter = replace(parameter, value=value)
            table[name] = parameter
        # The instance gets its own table so overrides never leak into the class defaults.
        self.parameters = table

    def _unknown_parameter_message(self, name: str, known: dict[str, Parameter]) -> str:
        names = ", ".join(sorted(known)) or "(none)"
        return f"{type(self).__name__} has no parameter {name!r}; known parameters: {names}"

    def param(self, name: str) -> float:
        """The value of parameter ``name``, in its declared unit."""
        try:
            return self.parameters[name].value
        except KeyError:
            raise PlantParameterError(
                self._unknown_parameter_message(name, self.parameters)) from None

    def require_positive(self, *names: str) -> None:
        """Raises PlantParameterError unless every named parameter is > 0."""
        for name in names:
            if not self.param(name) > 0.0:
                raise PlantParameterError(
                    f"{type(self).__name__}: parameter {name!r} must be > 0, "
                    f"got {self.param(name)!r}")

    def initial_state(self) -> np.ndarray:
        """The state at t = 0 (units of ``states``); zeros unless a subclass says otherwise."""
        return np.zeros(len(self.states))

    @abc.abstractmethod
    def derivatives(self, t_s: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """dx/dt at time ``t_s`` (s) for state ``x`` and input ``u`` (state units per s)."""

    def output(self, t_s: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Outputs at ``t_s`` (s): C x + D u for linear plants, else the state itself."""
        form = self.linear()
        if form is None:
            return np.array(x, dtype=float)
        return form.C @ x + form.D @ u

    def linear(self) -> LinearForm | None:
        """The plant's (A, B, C, D) in its current mode, or None for a nonlinear plant."""
        return None

    def jacobian(self, t_s: float, x: np.ndarray, u: np.ndarray) -> np.ndarray | None:
        """d(dx/dt)/dx at ``t_s`` (1/s), or None to let implicit solvers estimate it."""
        form = self.linear()
        return None if form is None else form.A

    def events(self) -> tuple[EventSpec, ...]:
        """The events the solver must locate; none by default."""
        return ()

    def event_value(self, name: str, t_s: float, x: np.ndarray, u: np.ndarray) -> float:
        """The zero-crossing function of event ``name`` at ``t_s`` (s).

        The default evaluates an event declared with an ``affine`` form."""
        for spec in self.events():
            if spec.name == name and spec.affine is not None:
                return spec.affine.value(x, u)
        known = ", ".join(e.name for e in self.events()) or "(none)"
        raise UnknownNameError(f"{type(self).__name__} has no event {name!r}; "
                               f"known events: {known}")

    def on_event(self, name: str, t_s: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The state just after event ``name`` fired at ``t_s`` (s); unchanged by default."""
        return x

    def on_inputs(self, t_s: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Called when the inputs change to ``u`` at ``t_s`` (s), and at reset; returns the
        state, unchanged by default. A plant whose linear form depends on a digital input
        (a bridge's direction pins) switches its mode here, so ZOH stays exact."""
        return x

    def index_of_state(self, name: str) -> int:
        """Position of state ``name`` in the state vector."""
        return self._index(self.states, name, "state")

    def index_of_input(self, name: str) -> int:
        """Position of input ``name`` in the input vector."""
        return self._index(self.inputs, name, "input")

    def index_of_output(self, name: str) -> int:
        """Position of output ``name`` in the output vector."""
        return self._index(self.outputs, name, "output")

    def _index(self, signals: tuple[Signal, ...], name: str, kind: str) -> int:
        for index, signal in enumerate(signals):
            if signal.name == name:
                return index
        raise UnknownNameError(f"{type(self).__name__} has no {kind} {name!r}; "
                              f"known {kind}s: {_names(signals)}")

    def snapshot(self) -> object:
        """A copy of the discrete mode state (the attributes in ``mode_attributes``)."""
        return {name: copy.deepcopy(getattr(self, name)) for name in self.mode_attributes}

    def restore(self, snap: object) -> None:
        """Puts back the discrete mode state saved by ``snapshot``."""
        if not isinstance(snap, dict) or set(snap) != set(self.mode_attributes):
            raise ValueError(f"{type(self).__name__}: not a snapshot of this plant")
        for name, value in snap.items():
            setattr(self, name, copy.deepcopy(value))
