"""evolve_proxy: determinism, the scaled search composed back to physical units, reported numbers."""

import numpy as np
import pytest

from casadi_sngp import fuzzy_v_iteration, magman
from casadi_sngp.proxy import OrderClassFitness, make_training_set
from casadi_sngp.proxy.evolve import evolve_proxy, proxy_seed
from casadi_sngp.sngp.expression import Expression, ExprNode


@pytest.fixture(scope="module")
def training_set():
    plant = magman()
    return make_training_set(plant, fuzzy_v_iteration(plant, grid=(9, 11), method="policy"))


def test_affine_inputs_are_bit_exact():
    e = Expression((ExprNode("var", var=0), ExprNode("var", var=1), ExprNode("mul", (0, 1)), ExprNode("sin", (2,))), ("a", "b"))
    off, sc = np.array([0.3, -2.0]), np.array([4.0, 0.125])
    X = np.random.default_rng(0).normal(size=(500, 2))
    phys = e.with_affine_inputs(off, sc)
    assert np.array_equal(phys.evaluate(X), e.evaluate((X - off) * sc))
    assert phys.variables == e.variables


def test_evolved_proxy_numbers_are_consistent(training_set):
    ts = training_set
    a = evolve_proxy(ts, seed=7, iterations=150)
    b = evolve_proxy(ts, seed=7, iterations=150)
    c = evolve_proxy(ts, seed=8, iterations=150)
    # pure function of the seed
    assert a.fitness == b.fitness and np.array_equal(a.history, b.history)
    assert not (np.array_equal(a.history, c.history) and a.fitness == c.fitness)
    # the physical-unit expression reproduces the engine's best fitness (hill climbing never worsens it)
    f = OrderClassFitness(ts)
    P = a.proxy(ts.inputs()).reshape(1, -1)
    assert f(P)[0] == pytest.approx(a.history[-1], rel=1e-9, abs=1e-12)
    assert np.all(np.diff(a.history) <= 1e-12)
    assert f.coverage(P)[0] == pytest.approx(a.coverage)
    assert a.fitted.shape == (ts.n_samples,) and a.fitted.mean() == pytest.approx(a.coverage)


def test_proxy_seeds_are_distinct_and_stable():
    seeds = [proxy_seed(0, k) for k in range(10)]
    assert len(set(seeds)) == 10
    assert seeds == [proxy_seed(0, k) for k in range(10)]
    assert proxy_seed(1, 0) != proxy_seed(0, 0)
