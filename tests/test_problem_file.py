"""Generic problems from TOML: the issue's example schema, and every error listed at once."""

import numpy as np
import pytest

from hbtool.config.problem import load_problem, problem_from_dict
from hbtool.exceptions import ConfigError

EXAMPLES = __import__("pathlib").Path(__file__).resolve().parents[1] / "examples"


def test_two_dof_unilateral_example():
    system, sweep = load_problem(EXAMPLES / "two_dof_unilateral.toml")
    np.testing.assert_allclose(system.damping, 0.03 * system.stiffness)
    assert [type(e).__name__ for e in system.elements] == ["UnilateralSpring"]
    f, k, _ = system.elements[0].law(np.array([0.5, 1.5]), np.zeros(2))
    np.testing.assert_allclose(f, [0.0, 50.0])
    np.testing.assert_allclose(system.excitation.cos, [[0.0, 0.1]])
    assert (sweep.omega_start, sweep.omega_end, sweep.harmonics, sweep.time_samples) == (0.8, 0.5, 21, 1024)


@pytest.mark.parametrize("name", ["duffing.toml", "two_dof_backlash.toml"])
def test_other_examples_load(name):
    system, sweep = load_problem(EXAMPLES / name)
    assert system.n_dof == system.directions.shape[1]
    assert sweep.omega_start > 0


def test_every_problem_is_listed_at_once():
    data = {
        "system": {"mass": [[1.0, 0.0], [0.0, 1.0]], "stiffness": [[1.0]], "springs": 3},
        "nonlinearity": [
            {"type": "quartic_spring", "direction": [1.0, 0.0]},
            {"type": "backlash", "direction": [1.0], "stiffness": 5.0, "gap": 0.5},
        ],
        "forcing": {"cos": [0.1]},
        "continuation": {"omega_start": 1.0},
    }
    with pytest.raises(ConfigError) as err:
        problem_from_dict(data)
    msg = str(err.value)
    for needle in (
        "unknown key system.springs",
        "system.stiffness must be 2 x 2",
        "nonlinearity[0].type",
        "nonlinearity[1].direction",
        "forcing.cos",
        "missing continuation.omega_end",
    ):
        assert needle in msg, needle


def test_bad_element_value_names_it():
    data = {
        "system": {"mass": [[1.0]], "stiffness": [[1.0]]},
        "nonlinearity": [{"type": "tanh_friction", "direction": [1.0], "force": 0.05, "eps": -1.0}],
        "forcing": {"cos": [0.1]},
        "continuation": {"omega_start": 0.9, "omega_end": 1.1},
    }
    with pytest.raises(ConfigError, match=r"nonlinearity\[0\]: tanh_friction_0.eps must be > 0"):
        problem_from_dict(data)


def test_missing_file():
    with pytest.raises(ConfigError, match="does not exist"):
        load_problem("/nonexistent/problem.toml")
