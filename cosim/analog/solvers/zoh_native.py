"""The ZOH step and affine event scan of a piecewise-linear plant in C (``_zohscan.c``).

``ZohSolver.advance_quiet`` in numpy is the reference. With the extension built, a
synchronisation of a plant whose every event declares its affine form (``disk_actuator``)
is one C call instead: the states at the scan's samples from the cached stacked
matrices, every event at each of them, and the end state when nothing crosses. A crossing
goes back to the Python path, which locates it from the same start. The event values
are the bits of the Python scan; the states agree with numpy's to the last bits (its
matrix product may sum in another order), which the tests bound.

``COSIM_NATIVE_PLANT=0`` or ``COSIM_FASTIO=0`` (read when a solver is made), or
``ZohSolver(native=False)``, keeps the numpy path.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from types import ModuleType

import numpy as np

from cosim.analog.plant import AffineEvent, LinearForm, Plant
from cosim.switches import switch_on

NativeAdvance = Callable[[np.ndarray, int, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                          np.ndarray, np.ndarray], int]
"""(stacked M, samples, x0, u, event table, out, [C D], y) -> 0 (out holds the end state,
y its outputs) or 1 (a crossing)."""
NO_OUTPUTS = np.zeros(0)
NO_OUTPUTS.setflags(write=False)

MAX_STATES, MAX_INPUTS, MAX_EVENTS = 32, 8, 16  # as _zohscan.c's ZS_MAX_*


def _module() -> ModuleType | None:
    try:
        return importlib.import_module("cosim.analog.native._zohscan")
    except ImportError:
        return None


def native_advance() -> NativeAdvance | None:
    """The C step-and-scan, or None: not built, or switched off by ``COSIM_NATIVE_PLANT=0``
    or ``COSIM_FASTIO=0``."""
    if not (switch_on("COSIM_NATIVE_PLANT") and switch_on("COSIM_FASTIO")):
        return None
    module = _module()
    if module is None:
        return None
    advance: NativeAdvance = module.advance
    return advance


NativeAdvanceList = Callable[[np.ndarray, int, np.ndarray, np.ndarray, np.ndarray,
                              np.ndarray, np.ndarray], "list[float] | int"]
"""(stacked M, samples, x0, u, event table, out, [C D]) -> the end state's outputs as a
list (out holds the end state) or 1 (a crossing): ``advance`` without the y array."""


def native_advance_list() -> NativeAdvanceList | None:
    """The C step-and-scan returning the outputs as a list, or None: as
    :func:`native_advance`, or switched off by ``COSIM_NATIVE_OUTPUT_LIST=0`` (then
    ``advance`` and ``y.tolist()``: the same floats)."""
    if native_advance() is None:
        return None
    if not switch_on("COSIM_NATIVE_OUTPUT_LIST"):
        return None
    module = _module()
    advance_list: NativeAdvanceList | None = getattr(module, "advance_list", None)
    return advance_list


def event_table(forms: Sequence[AffineEvent], directions: Sequence[int], n_states: int,
                n_inputs: int) -> np.ndarray | None:
    """The C scan's description of these events (see ``_zohscan.c``), or None when the
    plant is too large for it."""
    if not (0 < n_states <= MAX_STATES and n_inputs <= MAX_INPUTS
            and len(forms) <= MAX_EVENTS):
        return None
    values: list[float] = [float(len(forms))]
    for form, direction in zip(forms, directions, strict=True):
        rows = form.C.shape[0]
        values += [float(direction), float(rows)]
        for k in range(rows):
            values += form.C[k].tolist()
            # An event without input terms has D of width 0: its input coefficients are 0.
            values += form.D[k].tolist() if form.D.shape[1] else [0.0] * n_inputs
            values.append(float(form.e[k]))
    table = np.array(values, dtype=float)
    table.setflags(write=False)
    return table


# output_matrix's answers by (plant class, C, D): a testbench run builds a new plant and
# solver, and the check's two output() calls and comparisons per amplifier mode cost a
# 20 ms disk seek about 2 % of its wall time.
_OUTPUT_MATRICES_KEPT = 256
_output_matrices: dict[tuple[object, ...], np.ndarray | None] = {}


def output_matrix(plant: Plant, form: LinearForm) -> np.ndarray | None:
    """[C D] of ``form`` (C-contiguous, read-only) when the plant declares
    ``outputs_linear`` and ``plant.output`` agrees (checked at two points and two times, to
    1e-12), else None: then the outputs are the plant's own to compute. The answer is kept
    per plant class and (C, D) content: a class's ``output`` is the same function for
    every instance with the same form."""
    n, m, p = len(plant.states), len(plant.inputs), len(plant.outputs)
    if not plant.outputs_linear or form.C.shape != (p, n) or form.D.shape != (p, m) \
            or p == 0:
        return None
    key = (type(plant), type(getattr(plant, "inner", None)), form.C.shape, form.D.shape,
           form.C.dtype.str, form.D.dtype.str, form.C.tobytes(), form.D.tobytes())
    if key in _output_matrices:
        return _output_matrices[key]
    matrix = _checked_output_matrix(plant, form, n, m, p)
    if len(_output_matrices) >= _OUTPUT_MATRICES_KEPT:
        _output_matrices.pop(next(iter(_output_matrices)))
    _output_matrices[key] = matrix
    return matrix


def _checked_output_matrix(plant: Plant, form: LinearForm, n: int, m: int,
                           p: int) -> np.ndarray | None:
    matrix = np.ascontiguousarray(np.hstack((form.C, form.D)), dtype=float)
    for t_s, scale in ((0.0, 1.0), (1.0, -0.75)):
        x = scale * (1.0 + 0.25 * np.arange(n))
        u = scale * (0.5 - 0.125 * np.arange(m))
        got = np.asarray(plant.output(t_s, x, u), dtype=float)
        if got.shape != (p,) or not np.allclose(got, matrix @ np.concatenate((x, u)),
                                                rtol=1e-12, atol=1e-300):
            return None
    matrix.setflags(write=False)
    return matrix
