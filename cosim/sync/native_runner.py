"""What the native plant runners share (:mod:`native_plant`, :mod:`native_stepper`,
:mod:`native_zoh`): a PlantRunner whose committed instant and sync count live in a C
record (``native``) until something needs PlantRunner's own code, and in a dict
(``_python``) from then on, for good.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cosim.sync.plant_runner import PlantRunner


class NativeRunner(PlantRunner):
    """PlantRunner's interface over a C record with ``cycles`` and ``syncs`` fields.

    A subclass sets ``native`` (with ``x``, ``u``, ``time_s``, ``cycles`` and ``syncs``),
    ``_n`` and ``_m`` (the states and inputs it holds), ``_python = None`` and
    ``_native_plant`` (and ``_native_solver``, when another solver must move the runner to
    Python too) before PlantRunner's ``__init__``, and defines :meth:`_to_python`. Another
    plant or solver than the runner was built for, or an event sink, moves it to Python.
    """

    native: Any
    _python: dict[str, Any] | None
    _n: int
    _m: int

    def _to_python(self) -> None:
        """Hold the state in Python from now on, where C left it."""
        raise NotImplementedError

    @property
    def plant(self) -> Any:
        """The plant (another one than the native plant moves the runner to Python)."""
        return self._plant

    @plant.setter
    def plant(self, plant: Any) -> None:
        if plant is not getattr(self, "_native_plant", plant):
            self._to_python()
        self._plant = plant

    @property
    def solver(self) -> Any:
        """The solver (another one than the runner was built for moves it to Python)."""
        return self._solver

    @solver.setter
    def solver(self, solver: Any) -> None:
        built_for = getattr(self, "_native_solver", None)
        if built_for is not None and solver is not built_for:
            self._to_python()
        PlantRunner.solver.fset(self, solver)  # type: ignore[attr-defined]

    def connect_event(self, name: str, sink: Any) -> None:
        """Call ``sink(cycle, level)`` at each crossing of plant event ``name``."""
        self._to_python()
        super().connect_event(name, sink)

    @property
    def cycles(self) -> int:
        """The committed instant, in cycles."""
        if self._python is not None:
            return int(self._python["cycles"])
        return int(self.native.cycles)

    @cycles.setter
    def cycles(self, value: int) -> None:
        if self._python is not None:
            self._python["cycles"] = value
        else:
            self.native.cycles = value

    @property
    def syncs(self) -> int:
        """Synchronisations so far (native and Python)."""
        if self._python is not None:
            return int(self._python["syncs"])
        return int(self.native.syncs)

    @syncs.setter
    def syncs(self, value: int) -> None:
        if self._python is not None:
            self._python["syncs"] = value
        else:
            self.native.syncs = value

    @property
    def state(self) -> np.ndarray:
        """The plant state at the committed instant (a copy while C holds it)."""
        if self._python is not None:
            held: np.ndarray = self._python["state"]
            return held
        return np.array(self.native.x[: self._n])

    @state.setter
    def state(self, value: Any) -> None:
        if self._python is not None:
            self._python["state"] = value
        else:
            self.native.x[: self._n] = np.asarray(value, dtype=float).tolist()

    @property
    def inputs(self) -> np.ndarray:
        """The held inputs (a copy while C holds them)."""
        if self._python is not None:
            held: np.ndarray = self._python["inputs"]
            return held
        return np.array(self.native.u[: self._m])

    @inputs.setter
    def inputs(self, value: Any) -> None:
        if self._python is not None:
            self._python["inputs"] = value
        else:
            self.native.u[: self._m] = np.asarray(value, dtype=float).tolist()

    @property
    def time_s(self) -> float:
        """The committed instant, in seconds (mid-interval at an event, in Python)."""
        if self._python is not None:
            return float(self._python["time_s"])
        return float(self.native.time_s)

    @time_s.setter
    def time_s(self, value: float) -> None:
        if self._python is not None:
            self._python["time_s"] = value
        else:
            self.native.time_s = value
