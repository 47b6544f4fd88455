"""Levenberg–Marquardt on the constants (optimize_constants): recovery, never worse, determinism, input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from casadi_sngp.sngp import SNGP, Expression, ExprNode, MSEFitness, SNGPRegressor
from casadi_sngp.sngp.constants import expression_constants, optimize_constants
from casadi_sngp.sngp.reductions import dot


def _c(v):
    return ExprNode("const", value=float(v))


def _wave(a, w, b):
    """a · sin(w·x + b) (constants at nodes 0, 2, 4)."""
    return Expression(
        (_c(a), ExprNode("var", var=0), _c(w), ExprNode("mul", (2, 1)), _c(b), ExprNode("add", (3, 4)),
         ExprNode("sin", (5,)), ExprNode("mul", (0, 6))),
        ("x",),
    )


X = np.linspace(-2, 2, 41)[:, None]


def _mse(expr, y):
    d = expr.evaluate(X) - y
    return dot(d, d) / y.shape[0]  # the library's own (machine-independent) sum


def test_recovers_the_constants_of_a_smooth_model():
    y = _wave(2.0, 1.3, 0.4).evaluate(X)
    res = optimize_constants(_wave(1.6, 1.1, 0.1), X, y, iterations=50)
    assert res.fitness_before > 1e-2 and res.fitness_after < 1e-24
    np.testing.assert_allclose(expression_constants(res.expression)[1], [2.0, 1.3, 0.4], rtol=1e-10)
    assert res.fitness_after == _mse(res.expression, y)
    assert 0 < res.accepted <= res.rounds <= 50


def _never_worse(expr, y, iterations=20):
    res = optimize_constants(expr, X, y, iterations=iterations)
    with np.errstate(all="ignore"):
        start = _mse(expr, y)
    start = start if np.isfinite(start) else np.inf
    assert res.fitness_before == start
    assert res.fitness_after <= start
    if res.expression is expr:
        assert res.fitness_after == start
    else:
        assert res.fitness_after < start
        assert res.fitness_after == _mse(res.expression, y)
    return res


@pytest.mark.parametrize("case", ["optimal", "no constants", "sqrt kink", "head clamp", "huge"])
def test_never_worse_than_the_start(case):
    x = X[:, 0]
    if case == "optimal":  # already exact: nothing to gain, the start comes back
        expr, y = _wave(2.0, 1.3, 0.4), _wave(2.0, 1.3, 0.4).evaluate(X)
        assert _never_worse(expr, y).expression is expr
        return
    if case == "no constants":
        expr = Expression((ExprNode("var", var=0), ExprNode("sin", (0,))), ("x",))
        res = _never_worse(expr, x**2)
        assert res.expression is expr and res.rounds == 0
        return
    if case == "sqrt kink":  # sqrt(|x - c|) with c on a sample: the Jacobian is not finite there
        expr = Expression((ExprNode("var", var=0), _c(X[20, 0]), ExprNode("sub", (0, 1)), ExprNode("sqrt", (2,))),
                          ("x",))
        _never_worse(expr, np.sqrt(np.abs(x - 0.3)))
        return
    if case == "head clamp":  # a constant sub-expression clamped to ±HEAD_LIMIT: flat in its constant
        expr = Expression((_c(50.0), ExprNode("exp", (0,), head=True), ExprNode("var", var=0),
                           ExprNode("mul", (1, 2))), ("x",))
        _never_worse(expr, 3.0 * x)
        return
    expr = _wave(1e150, 1.0, 0.0)  # squared residuals overflow: not finite, nothing to do
    res = _never_worse(expr, x)
    assert res.expression is expr


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), node=st.integers(0, 199))
def test_never_worse_on_evolved_expressions(seed, node):
    """Any node of an evolved population (protected ops, head clamps, shared constants)."""
    rng = np.random.default_rng(seed)
    y = np.sin(rng.uniform(0.5, 2) * X[:, 0]) + rng.uniform(-1, 1) * X[:, 0] ** 2
    res = SNGP(max_iterations=30, time_limit=None, random_state=seed,
               tail_functions=("add", "sub", "mul", "sin", "sqrt", "exp", "ln", "div")).run(X, MSEFitness(y))
    _never_worse(res.expression_of(node), y, iterations=10)


def test_regressor_option_is_deterministic_and_not_worse():
    rng = np.random.default_rng(3)
    Xr = rng.uniform(-1, 1, (40, 1))
    y = 1.7 * np.sin(2.3 * Xr[:, 0]) + 0.25
    kw = dict(population_size=60, max_iterations=300, time_limit=None, random_state=2)
    plain = SNGPRegressor(**kw).fit(Xr, y)
    a = SNGPRegressor(optimize_constants=30, **kw).fit(Xr, y)
    b = SNGPRegressor(optimize_constants=30, **kw).fit(Xr, y)
    assert a.expression_ == b.expression_ and a.fitness_ == b.fitness_
    assert plain.constant_optimisation_ is None
    assert a.constant_optimisation_.fitness_before == pytest.approx(plain.fitness_, rel=1e-9)
    assert a.fitness_ <= plain.fitness_
    assert a.fitness_ == pytest.approx(np.mean((a.predict(Xr) - y) ** 2), rel=1e-12)


@pytest.mark.parametrize("kw, match", [
    ({"iterations": 0}, "iterations must be an integer >= 1"),
    ({"X": np.zeros((5, 2))}, r"X must have shape \(n, 1\)"),
    ({"y": np.zeros(3)}, r"y must have shape \(41,\)"),
])
def test_bad_input(kw, match):
    args = {"X": X, "y": X[:, 0], **kw}
    with pytest.raises(ValueError, match=match):
        optimize_constants(_wave(1.0, 1.0, 0.0), args.pop("X"), args.pop("y"), **args)


def test_regressor_rejects_a_bad_option():
    with pytest.raises(ValueError, match="optimize_constants must be an integer >= 0"):
        SNGPRegressor(optimize_constants=-1, max_iterations=5).fit(X, X[:, 0])
