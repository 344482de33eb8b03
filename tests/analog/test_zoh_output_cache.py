"""The native ZOH step's [C D] check is made once per plant class and form content."""

from __future__ import annotations

import numpy as np

from cosim.analog.models.disk_actuator import DiskActuator
from cosim.analog.solvers import zoh_native


class CountingDisk(DiskActuator):
    """A DiskActuator counting its output() calls."""

    calls = 0

    def output(self, t_s: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        CountingDisk.calls += 1
        return super().output(t_s, x, u)


class WrongDisk(DiskActuator):
    """Declares linear outputs but computes something else: never given a matrix."""

    def output(self, t_s: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return super().output(t_s, x, u) + 1.0


def test_a_second_plant_of_the_class_reuses_the_checked_matrix() -> None:
    first, second = CountingDisk(), CountingDisk()
    matrix = zoh_native.output_matrix(first, first.linear())
    assert matrix is not None and CountingDisk.calls == 2   # checked at two points
    again = zoh_native.output_matrix(second, second.linear())
    assert again is matrix and CountingDisk.calls == 2
    form = first.linear()
    assert np.array_equal(matrix, np.hstack((form.C, form.D)))
    # Other parameters give another form (the coil resistance is in the linear mode's
    # bridge-voltage row of C): checked for it.
    other = CountingDisk(coil_resistance_ohm=9.0)
    assert not np.array_equal(other.linear().C, form.C)
    assert zoh_native.output_matrix(other, other.linear()) is not None
    assert CountingDisk.calls == 4


def test_a_plant_whose_outputs_disagree_gets_none_every_time() -> None:
    for _ in range(2):
        plant = WrongDisk()
        assert zoh_native.output_matrix(plant, plant.linear()) is None
