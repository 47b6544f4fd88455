"""The session fixtures of conftest.py: one Table II V̂ per plant, shared read-only, and a copy for a test
that changes one."""

import numpy as np
import pytest

from casadi_sngp.value import fuzzy_v_iteration


def test_the_table_ii_value_function_is_computed_once_and_is_v_iteration_at_the_defaults(table_ii, pendulum_table_ii):
    plant, vf = pendulum_table_ii
    assert table_ii("pendulum") is pendulum_table_ii and plant.name == vf.plant_name == "pendulum"
    assert vf.converged and vf.grid.counts == tuple(plant.defaults["grid"]) and vf.gamma == plant.defaults["gamma"]
    fresh = fuzzy_v_iteration(plant)
    assert fresh.iterations == vf.iterations
    np.testing.assert_array_equal(fresh.theta, vf.theta)


def test_the_shared_value_function_is_read_only_and_a_copy_is_a_tests_own(magman_table_ii, table_ii):
    plant, vf = magman_table_ii
    with pytest.raises(ValueError, match="read-only"):
        vf.theta[0] = 0.0
    with pytest.raises(ValueError, match="read-only"):
        vf.residuals[0] = 0.0
    same_plant, own = table_ii.copy("magman")
    assert same_plant is plant and own is not vf
    np.testing.assert_array_equal(own.theta, vf.theta)
    own.theta[0] += 1.0
    assert own.theta[0] != vf.theta[0]
    own.metadata["note"] = "changed"
    assert "note" not in vf.metadata


def test_the_tiny_budget_is_read_only(tiny_budget):
    with pytest.raises(TypeError):
        tiny_budget["proxies"] = 10
    assert {**tiny_budget, "proxies": 2}["proxies"] == 2 and tiny_budget["proxies"] == 1
