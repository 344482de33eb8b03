"""Exact zero-order-hold propagation of one linear form, for any interval length.

Over an interval h with u held, x(t0 + h) = x0 + (Φ(h) - I) x0 + Γ(h) u, where Φ and Γ
come from expm([[A, B], [0, 0]] h).  When A is diagonalisable with a well-conditioned
eigenvector matrix V, A = V Λ V⁻¹ gives Φ(h) - I = V diag(expm1(λh)) V⁻¹ and
Γ(h) = V diag(expm1(λh)/λ) V⁻¹ B (h for λ = 0) without calling expm.  Φ - I is stored
instead of Φ so that short steps add a small, accurately computed change to x0.

Both routes end in one real matrix per interval, M(h) = [Φ(h) - I, Γ(h)], applied as
x0 + M(h) [x0; u].  On a small plant a numpy call costs far more than its arithmetic, so
M is kept per interval length: a hit costs three numpy calls (``ndarray.dot``, whose
dispatch is half that of ``@`` at these sizes), where the modal vector route took eleven.
Interval lengths repeat in a co-simulation (the same cycle counts between the same
accesses); where they differ only in their last bits, a miss costs about what the vector
route did.  Results stay a pure function of (x0, u, h): M(h) is a function of h alone,
and a hit returns the very matrix a miss would build.

An event scan needs the state at several fractions of one interval; ``states_along``
returns all of them from one stacked matrix (kept under the same interval length) in one
matrix product.

``shared_discretisation`` hands every solver of a process the same discretisation for
the same (A, B) content: a testbench run builds a new plant and solver, and its three
amplifier modes' eigendecompositions and some 95 interval lengths' matrices took about
a tenth of a 20 ms disk seek's wall time to rebuild. Sharing changes no result, because
every matrix is a function of (A, B, h) alone.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict

import numpy as np
import scipy.linalg

from cosim.analog.plant import LinearForm

# Eigenvalues smaller than this are exact zeros of A in practice (a free integrator);
# dividing by them would overflow, and their Γ entry is just h.
_ZERO_RATE_PER_S = 1e-290
# Besides at most ``cache_size`` interval lengths, at most this many matrices per length on
# average: an event scan of a long interval keeps up to 64 (one per sample).
_MATRICES_PER_LENGTH = 4


def _equilibrated_condition(vectors: np.ndarray) -> float:
    """cond(V) after scaling its rows and columns to unit norm.

    Diagonal scaling (a state in mV instead of V) changes cond(V) without changing the
    relative accuracy of V diag(.) V⁻¹, so only the scale-free part is judged.
    """
    rows = np.linalg.norm(vectors, axis=1, keepdims=True)
    if np.any(rows == 0.0):
        return math.inf
    scaled = vectors / rows
    scaled = scaled / np.linalg.norm(scaled, axis=0, keepdims=True)
    return float(np.linalg.cond(scaled))


def sample_offsets_s(h_s: float, samples: int) -> list[float]:
    """Offsets (s) into an interval of ``h_s`` where an event scan samples: k h / samples
    for k = 1..samples, the last one exactly ``h_s``."""
    return [h_s * k / samples for k in range(1, samples)] + [h_s]


# Discretisations kept for sharing, by content: a plant switching among ~50 forms fits.
_SHARED_KEPT = 128
_shared: dict[tuple[object, ...], ZohDiscretisation] = {}
_shared_lock = threading.Lock()  # simulations run from several threads share them


def shared_discretisation(form: LinearForm, *, cache_size: int = 256,
                          fast_path: bool = True,
                          max_condition: float = 1e3) -> ZohDiscretisation:
    """The process's discretisation of ``form``'s (A, B) with these options, built on first
    use (its matrices are a function of the content alone, so any user gets the bits a
    fresh one would give)."""
    a, b = form.A, form.B
    key = (a.shape, b.shape, a.dtype.str, b.dtype.str, a.tobytes(), b.tobytes(),
           cache_size, fast_path, max_condition)
    with _shared_lock:
        disc = _shared.get(key)
        if disc is None:
            disc = ZohDiscretisation(form, cache_size=cache_size, fast_path=fast_path,
                                     max_condition=max_condition)
            if len(_shared) >= _SHARED_KEPT:
                _shared.pop(next(iter(_shared)))
            _shared[key] = disc
    return disc


class ZohDiscretisation:
    """[Φ(h) - I, Γ(h)] of one LinearForm, for arbitrary interval lengths h (s)."""

    def __init__(self, form: LinearForm, *, cache_size: int = 256, fast_path: bool = True,
                 max_condition: float = 1e3) -> None:
        a, b = form.A, form.B
        self.n_states = a.shape[0]
        self.n_inputs = b.shape[1]
        self._b = b
        self._augmented = np.zeros((self.n_states + self.n_inputs,) * 2)
        self._augmented[: self.n_states, : self.n_states] = a
        self._augmented[: self.n_states, self.n_states:] = b
        # (h, samples) -> M at every sample offset, stacked (see ``states_along``).
        self._cache: OrderedDict[tuple[float, int], np.ndarray] = OrderedDict()
        self._lock = threading.Lock()  # a shared one is used from several threads
        # h -> the (Φ - I, Γ) views ``matrices`` returned, so a hit returns the same ones.
        self._views: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._cache_size = cache_size
        self._cached_matrices = 0
        # For the native ZOH step (ZohSolver): per event-sample limit, h -> (samples,
        # stacked matrices), both functions of h: kept here so that they are shared too.
        self.native_steps: dict[int, dict[float, tuple[int, np.ndarray]]] = {}

        eigenvalues, vectors = np.linalg.eig(a)
        finite = bool(np.all(np.isfinite(eigenvalues)))
        self.fastest_rate_per_s = float(np.max(np.abs(eigenvalues))) if finite else math.inf
        self.condition = _equilibrated_condition(vectors) if finite else math.inf
        self.uses_eigen = fast_path and self.condition <= max_condition
        if self.uses_eigen:
            self._prepare_eigen(eigenvalues, vectors)

    def _prepare_eigen(self, eigenvalues: np.ndarray, vectors: np.ndarray) -> None:
        # Mode j adds expm1(λ_j h) v_j [w_j, (V⁻¹B)_j / λ_j] to M(h) (v_j column j of V,
        # w_j row j of V⁻¹); a zero mode adds h v_j [0, (V⁻¹B)_j], its limit.  Each part is
        # flattened into one row of K, so M at several h is one product coefficients @ K.
        n, m = self.n_states, self.n_inputs
        zero = np.abs(eigenvalues) < _ZERO_RATE_PER_S
        v_inv = np.linalg.inv(vectors)
        v_inv_b = v_inv @ self._b
        inv_lam = np.where(zero, 0.0, 1.0 / np.where(zero, 1.0, eigenvalues))
        rows = np.concatenate((v_inv, v_inv_b * inv_lam[:, None]), axis=1)
        parts = (vectors.T[:, :, None] * rows[:, None, :]).reshape(n, n * (n + m))
        self._rates = eigenvalues[~zero]
        # numpy returns real arrays when every eigenvalue is real: then so is every product.
        # Otherwise Re(c @ K) = c.view(float) @ K2, with K2 interleaving Re K and -Im K.
        self._complex = np.iscomplexobj(eigenvalues)
        modal = parts[~zero]
        if self._complex:
            modal = np.stack((modal.real, -modal.imag), axis=1).reshape(-1, n * (n + m))
        self._has_zero = bool(np.any(zero))
        if self._has_zero:
            at_zero = (vectors.T[zero][:, :, None] * np.concatenate(
                (np.zeros((int(zero.sum()), n)), v_inv_b[zero]), axis=1)[:, None, :])
            # A real matrix's zero eigenvalue has a real eigenvector: .real drops zeros only.
            modal = np.concatenate((modal, at_zero.sum(axis=0).real.reshape(1, -1)))
        self._modal_parts = np.ascontiguousarray(modal, dtype=float)

    # --- building M -------------------------------------------------------------------

    def _eigen_stack(self, offsets_s: list[float]) -> np.ndarray:
        """M at every offset, shape (len(offsets), n (n + m)), by the eigen route."""
        taus = np.array(offsets_s)
        coefficients = np.expm1(np.multiply.outer(taus, self._rates))
        if self._complex:
            coefficients = coefficients.view(float)
        if self._has_zero:
            coefficients = np.concatenate((coefficients, taus[:, None]), axis=1)
        result: np.ndarray = coefficients.dot(self._modal_parts)
        return result

    def _expm_matrix(self, h_s: float) -> np.ndarray:
        full = scipy.linalg.expm(self._augmented * h_s)
        n = self.n_states
        change = full[:n, :]
        change[:, :n] -= np.eye(n)
        return change

    def _build(self, offsets_s: list[float]) -> np.ndarray:
        """M at every offset, stacked into one C-contiguous (len(offsets) n, n + m) array."""
        if self.uses_eigen:
            stack = self._eigen_stack(offsets_s)
        else:
            stack = np.array([self._expm_matrix(tau_s) for tau_s in offsets_s])
        # Both are C-contiguous already, so the reshape is a view.
        return stack.reshape(-1, self.n_states + self.n_inputs)

    def _stacked(self, h_s: float, samples: int) -> np.ndarray:
        """M at every ``sample_offsets_s(h_s, samples)``, stacked, from the LRU cache."""
        key = (h_s, samples)
        with self._lock:
            stacked = self._cache.get(key)
            if stacked is not None:
                self._cache.move_to_end(key)
                return stacked
            stacked = self._build(sample_offsets_s(h_s, samples))
            stacked.setflags(write=False)
            self._cache[key] = stacked
            self._cached_matrices += samples
            while len(self._cache) > 1 and (
                    len(self._cache) > self._cache_size
                    or self._cached_matrices > _MATRICES_PER_LENGTH * self._cache_size):
                evicted_key, _ = self._cache.popitem(last=False)
                self._cached_matrices -= evicted_key[1]
                if evicted_key[1] == 1:
                    self._views.pop(evicted_key[0], None)
            return stacked

    # --- using M ----------------------------------------------------------------------

    def stacked_matrices(self, h_s: float, samples: int) -> np.ndarray:
        """M at every ``sample_offsets_s(h_s, samples)`` (s), stacked as ``states_along``
        uses them: ``samples`` blocks of n rows of n + m, C-contiguous, read-only."""
        return self._stacked(h_s, samples)

    def matrices(self, h_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(Φ(h) - I, Γ(h)) for interval ``h_s`` (s), read-only, from a bounded LRU cache."""
        stacked = self._stacked(h_s, 1)
        views = self._views.get(h_s)
        if views is None:
            n = self.n_states
            views = self._views[h_s] = (stacked[:, :n], stacked[:, n:])
        return views

    def propagate(self, x0: np.ndarray, u: np.ndarray, h_s: float) -> np.ndarray:
        """The state ``h_s`` seconds after ``x0`` with ``u`` held (a new array)."""
        return x0 + self._stacked(h_s, 1).dot(np.concatenate((x0, u)))

    def states_along(self, x0: np.ndarray, u: np.ndarray, h_s: float,
                     samples: int) -> np.ndarray:
        """States at ``sample_offsets_s(h_s, samples)`` after ``x0``, one row each.

        The last row is the state at ``h_s``.  Each row is computed from ``x0`` directly
        (not chained), so no error builds up along the interval.
        """
        change = self._stacked(h_s, samples).dot(np.concatenate((x0, u)))
        return change.reshape(samples, self.n_states) + x0

    def state_at(self, x0: np.ndarray, u: np.ndarray, h_s: float) -> np.ndarray:
        """Like ``propagate``, but never filling the cache: for one-off times (root finding)."""
        change = self._cache.get((h_s, 1))
        if change is None:
            change = self._build([h_s])
        return x0 + change.dot(np.concatenate((x0, u)))

    def cached_lengths(self) -> int:
        """How many (interval length, sample count) pairs currently have cached matrices."""
        return len(self._cache)
