"""Locating plant events inside a step, and the restart loop shared by all solvers.

A crossing is counted in (t_a, t_b] only when the event function leaves a strictly
nonzero value: rising means g(t_a) < 0 <= g(t_b), falling g(t_a) > 0 >= g(t_b).  The
located time is the post-crossing end of a bracket around the root, so restarting there
never finds the same crossing again.

Limits, shared by every solver: crossings are detected from the event function's values
at step ends (ZOH: at samples spaced by the plant's fastest mode), so a function that
crosses zero and returns within one step is missed; and a jump of the event function at
t_a caused only by the new input (direct feedthrough) is not an event, because the
solver sees only the input held from t_a on.

``compile_affine_scan`` applies the same crossing rule to events that declare an affine
form, for a solver that samples many states per step (ZOH): one generated function
evaluates every event at every sample, with the bits ``event_value`` gives.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from cosim.analog.plant import AffineEvent, EventSpec, Plant, compile_generated
from cosim.analog.solvers.base import AdvanceResult, LocatedEvent, SolverError

# A bound on bracketed_crossing's iterations: with a bisection at least every third one,
# about 3 log2(step / tolerance) suffice (~130 for a 1 s step at 1e-15 s).
_MAX_ROOT_ITERATIONS = 400

StateAt = Callable[[float], np.ndarray]
"""The state at ``s`` seconds after the start of the step being searched."""

AffineScan = Callable[[list[float], list[list[float]], list[float]], bool]
"""(start state, later states, input), all lists of floats: whether any event crosses."""

Segment = Callable[[Plant, float, np.ndarray, np.ndarray, float],
                   tuple[float, np.ndarray, EventSpec | None]]
"""Integrates (plant, t_a_s, x_a, u, t1_s) up to t1_s or the first event; returns
(time reached, state there before on_event, the event or None)."""


def crossed(direction: int, before: float, after: float) -> bool:
    """Whether going from ``before`` to ``after`` is a crossing in ``direction`` (+1, -1, 0)."""
    if direction >= 0 and before < 0.0 <= after:
        return True
    return direction <= 0 and before > 0.0 >= after


_CROSSING_SOURCE = {+1: "{a} < 0.0 <= {b}", -1: "{a} > 0.0 >= {b}",
                    0: "({a} < 0.0 <= {b} or {a} > 0.0 >= {b})"}


def compile_affine_scan(forms: tuple[AffineEvent, ...], directions: tuple[int, ...]) -> AffineScan:
    """One function telling whether any of these affine events crosses (as ``crossed``)
    between consecutive states of a sampled interval.

    It evaluates every form's ``expression``, so the values are the bits ``value`` and
    ``Plant.event_value`` give; compiled, because a scan runs at every synchronisation and
    calling a function per event and sample costs several times the arithmetic.
    """
    before = [f"g{j}" for j in range(len(forms))]
    after = [f"h{j}" for j in range(len(forms))]
    crossings = " or ".join(_CROSSING_SOURCE[direction].format(a=a, b=b)
                            for direction, a, b in zip(directions, before, after, strict=True))
    lines = ["def scan(x, later, u):"]
    lines += [f"    {g} = {form.expression}" for g, form in zip(before, forms, strict=True)]
    lines.append("    for x in later:")
    lines += [f"        {h} = {form.expression}" for h, form in zip(after, forms, strict=True)]
    lines.append(f"        if {crossings}:")
    lines.append("            return True")
    lines.append(f"        {', '.join(before)} = {', '.join(after)}")
    lines.append("    return False")
    function: AffineScan = compile_generated("\n".join(lines) + "\n", "scan")
    return function


class EventScanner:
    """Evaluates and locates one plant's events along a trajectory with ``u`` held."""

    def __init__(self, plant: Plant, u: np.ndarray, time_tolerance_s: float) -> None:
        self.plant = plant
        self.specs = plant.events()
        self.u = u
        self.time_tolerance_s = time_tolerance_s

    def values(self, t_s: float, x: np.ndarray) -> list[float]:
        """Every event function at time ``t_s`` (s) and state ``x``."""
        return [float(self.plant.event_value(spec.name, t_s, x, self.u)) for spec in self.specs]

    def first_crossing(self, t_a_s: float, g_a: list[float], t_b_s: float, x_b: np.ndarray,
                       g_b: list[float],
                       state_at: StateAt) -> tuple[EventSpec, float, np.ndarray] | None:
        """The earliest crossing in (t_a_s, t_b_s] (s): (event, time, state), or None.

        ``g_a``/``g_b`` are the event values at the ends; ``state_at`` interpolates inside.
        Simultaneous crossings resolve in the order of ``plant.events()``.
        """
        best: tuple[float, int] | None = None
        for index, spec in enumerate(self.specs):
            if crossed(spec.direction, g_a[index], g_b[index]):
                offset_s = self._locate(spec.name, t_a_s, t_b_s - t_a_s, g_a[index],
                                        g_b[index], state_at)
                if best is None or offset_s < best[0]:
                    best = (offset_s, index)
        if best is None:
            return None
        offset_s, index = best
        length_s = t_b_s - t_a_s
        if offset_s >= length_s:
            return self.specs[index], t_b_s, x_b
        return self.specs[index], t_a_s + offset_s, np.asarray(state_at(offset_s), dtype=float)

    def _locate(self, name: str, t_a_s: float, length_s: float, g_a: float, g_b: float,
                state_at: StateAt) -> float:
        """Offset (s) from t_a_s of the crossing, on its post-crossing side."""
        # Below the resolution of the time axis itself there is nothing to search.
        tolerance_s = max(self.time_tolerance_s, 4.0 * math.ulp(abs(t_a_s) + length_s))
        if length_s <= tolerance_s:
            return length_s

        def g(offset_s: float) -> float:
            # The ends are pinned to the values that detected the crossing, so the bracket
            # is valid even if the interpolant disagrees with them by a rounding error.
            if offset_s <= 0.0:
                return g_a
            if offset_s >= length_s:
                return g_b
            x = state_at(offset_s)
            return float(self.plant.event_value(name, t_a_s + offset_s, x, self.u))

        return bracketed_crossing(g, g_a, g_b, length_s, tolerance_s)


def bracketed_crossing(g: Callable[[float], float], g_a: float, g_b: float, length_s: float,
                       tolerance_s: float) -> float:
    """The post-crossing end (s) of a bracket of width at most ``tolerance_s`` (s) around
    the crossing of ``g`` on (0, ``length_s``], where g(0) = ``g_a`` is strictly nonzero and
    g(length_s) = ``g_b`` is on the far side of zero (or zero).

    Illinois regula falsi (the secant point between the bracket's ends, the retained end's
    value halved when the same end is kept twice), with a bisection after two steps that
    did not halve the bracket, and every point at least tolerance_s / 2 inside the bracket.
    ``g`` is called only strictly inside (0, length_s). Written out rather than scipy's
    brentq so that the native DOPRI5 (cosim/analog/native/_dopri.c) can take the very same
    steps (and brentq's Python wrappers cost about as much as the evaluations themselves).
    """
    rising = g_a < 0.0
    a, b, ga, gb = 0.0, length_s, g_a, g_b
    margin_s, width_s = 0.5 * tolerance_s, length_s
    stalls = side = 0
    for _ in range(_MAX_ROOT_ITERATIONS):
        if width_s <= tolerance_s:
            break
        if stalls >= 2:
            s = a + 0.5 * width_s
            stalls = 0
        else:
            s = a + width_s * (ga / (ga - gb))
        s = min(max(s, a + margin_s), b - margin_s)
        value = g(s)
        if (value >= 0.0) if rising else (value <= 0.0):
            b, gb = s, value
            if side > 0:
                ga *= 0.5
            side = 1
        else:
            a, ga = s, value
            if side < 0:
                gb *= 0.5
            side = -1
        new_width_s = b - a
        stalls = stalls + 1 if new_width_s > 0.5 * width_s else 0
        width_s = new_width_s
    return b


def advance_with_events(plant: Plant, t0_s: float, x0: np.ndarray, u: np.ndarray, t1_s: float,
                        stop_at_event: bool, segment: Segment, max_events: int) -> AdvanceResult:
    """Runs ``segment`` from t0_s to t1_s (s), applying on_event at each located event."""
    located: list[LocatedEvent] = []
    t_s, x = t0_s, x0
    for _ in range(max_events + 1):
        t_s, x_before, spec = segment(plant, t_s, x, u, t1_s)
        t_s = float(t_s)
        if spec is None:
            return t_s, x_before, located
        x = np.array(plant.on_event(spec.name, t_s, x_before, u), dtype=float)
        if x.shape != x_before.shape:
            raise SolverError(f"{type(plant).__name__}.on_event({spec.name!r}) returned "
                              f"shape {x.shape}, expected {x_before.shape}")
        located.append(LocatedEvent(spec.name, t_s, x.copy()))
        if stop_at_event:
            return t_s, x, located
    raise SolverError(f"{type(plant).__name__}: more than {max_events} events between "
                      f"{t0_s!r} s and {t1_s!r} s; the event functions may chatter")
