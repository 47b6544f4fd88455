"""SNGPRegressor: recovery of simple targets, scikit-learn conventions, bad input, its config, exports of it."""

from __future__ import annotations

import numpy as np
import pytest

from casadi_sngp.sngp import Expression, SNGPRegressor


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, (200, 2))
    y = X[:, 0] ** 2 + X[:, 1]
    Xt = rng.uniform(-1, 1, (300, 2))
    return X, y, Xt, Xt[:, 0] ** 2 + Xt[:, 1]


@pytest.fixture(scope="module")
def fitted(data):
    X, y, _, _ = data
    return SNGPRegressor(max_iterations=3000, random_state=0).fit(X, y)


def test_recovers_simple_target(fitted, data):
    X, y, Xt, yt = data
    assert fitted.score(X, y) > 0.999
    assert fitted.score(Xt, yt) > 0.999
    assert fitted.n_features_in_ == 2
    assert isinstance(fitted.expression_, Expression)
    p = fitted.predict(Xt)
    assert p.shape == (300,)
    np.testing.assert_allclose(p, fitted.expression_.evaluate(Xt))
    # linear scaling is part of expression_: a + b*P
    a, b = fitted.scaling_
    P = fitted.result_.best_expression.evaluate(X)
    np.testing.assert_allclose(fitted.predict(X), a + b * P, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fitted.fitness_, np.mean((y - fitted.predict(X)) ** 2), rtol=1e-6, atol=1e-20)
    assert fitted.history_.shape == (fitted.result_.iterations,)
    assert np.all(np.diff(fitted.history_) <= 0)


def test_without_linear_scaling_and_determinism():
    rng = np.random.default_rng(1)
    X = rng.uniform(-1, 1, (100, 2))
    y = X[:, 0] * X[:, 1] + X[:, 0]
    kw = dict(max_iterations=1500, linear_scaling=False, random_state=3, population_size=120, genes=1)
    r1 = SNGPRegressor(**kw).fit(X, y)
    r2 = SNGPRegressor(**kw).fit(X, y)
    assert r1.scaling_ == (0.0, 1.0)
    assert r1.expression_ == r2.expression_ and np.array_equal(r1.history_, r2.history_)
    assert r1.score(X, y) > 0.99
    assert r1.fitness_ == pytest.approx(np.mean((y - r1.predict(X)) ** 2), rel=1e-9, abs=1e-20)


def test_params_stored_unvalidated_and_sklearn_api():
    r = SNGPRegressor(population_size=-3, functions=("nope",))  # stored as given; fit validates
    assert r.get_params()["population_size"] == -3
    r.set_params(population_size=50)
    assert r.population_size == 50
    with pytest.raises(ValueError, match="did you mean 'max_iterations'"):
        r.set_params(max_iteration=3)
    assert "population_size=50" in repr(r)


def test_unknown_kwargs_did_you_mean():
    with pytest.raises(ValueError, match="did you mean 'population_size'"):
        SNGPRegressor(populaton_size=10)
    with pytest.raises(TypeError, match="did you mean 'random_state'"):
        SNGPRegressor(random_sate=1)


_X = np.random.default_rng(0).uniform(size=(20, 2))
_Y = _X[:, 0]


@pytest.mark.parametrize(
    "params, X, y, match",
    [
        ({}, _X, _Y[:10], "different numbers of samples"),
        ({}, _X[:, 0], _Y, "X must be a 2-D array"),
        ({}, _X, np.c_[_Y, _Y], "y must be 1-D"),
        ({}, np.where(_X > 0.5, np.nan, _X), _Y, "X contains NaN"),
        ({}, _X, np.where(_Y > 0.5, np.inf, _Y), "y contains NaN or inf"),
        ({}, np.zeros((0, 2)), np.zeros(0), "0 sample\\(s\\)"),
        ({"functions": ()}, _X, _Y, "functions is empty"),
        ({"functions": ("add", "sine")}, _X, _Y, "unknown function 'sine'; did you mean 'sin'"),
        ({"head_functions": ("lnn",)}, _X, _Y, "did you mean 'ln'"),
        ({"functions": "add"}, _X, _Y, "sequence of names"),
        ({"population_size": 8}, _X, _Y, "too small for the 9 terminals"),
        ({"population_size": 0}, _X, _Y, "population_size must be an integer"),
        ({"constants": ()}, _X, _Y, "at least one constant"),
        ({"linear_scaling": "yes"}, _X, _Y, "linear_scaling"),
        ({"max_iterations": -1}, _X, _Y, "max_iterations"),
        ({"tune_constants": -1}, _X, _Y, "tune_constants must be an integer >= 0"),
    ],
)
def test_bad_input(params, X, y, match):
    with pytest.raises(ValueError, match=match):
        SNGPRegressor(**{"max_iterations": 5, **params}).fit(X, y)


def test_predict_checks(fitted):
    with pytest.raises(ValueError, match="not fitted"):
        SNGPRegressor().predict(_X)
    with pytest.raises(ValueError, match="X has 3 features, but SNGPRegressor is expecting 2 features as input"):
        fitted.predict(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="X contains NaN"):
        fitted.predict(np.array([[np.nan, 0.0]]))


def test_export_functions_take_the_fitted_regressor(fitted, data):
    import casadi
    import sympy

    from casadi_sngp.export import to_c, to_casadi, to_json, to_latex, to_numpy, to_sympy

    _, _, Xt, _ = data
    P = Xt[:50]
    ref = fitted.predict(P)
    e = to_sympy(fitted)
    assert e == to_sympy(fitted.expression_)
    syms = sorted(e.free_symbols, key=lambda s: s.name)
    assert [s.name for s in syms] == ["x0", "x1"]
    f = sympy.lambdify(syms, e, "numpy")
    np.testing.assert_allclose(np.broadcast_to(f(P[:, 0], P[:, 1]), ref.shape), ref, rtol=1e-9, atol=1e-12)
    tex = to_latex(fitted)
    assert tex == to_latex(fitted.expression_) and "x" in tex
    src = to_c(fitted, name="model")
    assert src == to_c(fitted.expression_, name="model") and "double model(" in src
    F = to_casadi(fitted)
    assert isinstance(F, casadi.Function)
    got = np.array([float(F(p)) for p in P])
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)
    F = to_casadi(fitted, kind="MX", name="m")
    assert F.name() == "m"
    assert np.array_equal(to_numpy(fitted)(P), ref)
    assert to_json(fitted) == to_json(fitted.expression_)
    # an unfitted regressor is refused with a hint, as is anything without an expression
    with pytest.raises(ValueError, match="must be fitted first"):
        to_latex(SNGPRegressor())
    with pytest.raises(ValueError, match="expected a casadi_sngp Expression"):
        to_c(object())


def test_the_regressor_runs_the_engine_on_its_config(data):
    from casadi_sngp.sngp import SNGP, MSEFitness, SNGPConfig

    X, y, _, _ = data
    reg = SNGPRegressor(population_size=60, max_iterations=150, time_limit=None, head_fraction=0.3,
                        mutations_per_iteration=2, random_state=3, linear_scaling=False, genes=1)
    assert reg.sngp_config() == SNGPConfig(population_size=60, max_iterations=150, time_limit=None,
                                           head_fraction=0.3, mutations_per_iteration=2)
    reg.fit(X, y)
    direct = SNGP(reg.sngp_config(), random_state=3).run(X, MSEFitness(y, linear_scaling=False))
    assert np.array_equal(reg.history_, direct.history)
    assert reg.expression_ == direct.best_expression and reg.fitness_ == direct.best_fitness


@pytest.mark.parametrize("linear_scaling", [True, False])
def test_constant_tuning_fits_better_and_stays_seeded(linear_scaling):
    X = np.linspace(-2.0, 2.0, 60)[:, None]
    y = 1.7 * np.sin(0.8 * X[:, 0]) + 0.3
    # the first seed from 4 on whose search ends on an expression with constants to tune (sin(x) alone,
    # linearly scaled, has none)
    for seed in range(4, 12):
        kw = dict(max_iterations=300, random_state=seed, linear_scaling=linear_scaling, genes=1)
        tuned = SNGPRegressor(tune_constants=200, **kw).fit(X, y)
        if tuned.constant_tuning_.rounds:
            break
    plain = SNGPRegressor(**kw).fit(X, y)
    again = SNGPRegressor(tune_constants=200, **kw).fit(X, y)
    assert plain.constant_tuning_ is None
    t = tuned.constant_tuning_
    assert t.rounds == 200
    assert t.fitness_before == pytest.approx(plain.fitness_, rel=1e-9)
    # same search, then a strictly better fit, reported as the model's own training MSE
    assert tuned.result_.best_fitness == plain.result_.best_fitness
    assert tuned.fitness_ < plain.fitness_
    assert tuned.fitness_ == pytest.approx(np.mean((tuned.predict(X) - y) ** 2), rel=1e-6)
    assert again.expression_ == tuned.expression_ and again.fitness_ == tuned.fitness_
    assert "tune_constants" in tuned.get_params()


# --------------------------------------------------------------------------------------------------------
# the PySR-style exports of the fitted regressor: model.sympy(), .latex(), .casadi(), .c()

@pytest.fixture(scope="module")
def exact():
    """y = x0² + x1, found exactly (one gene, seed 3: the search stops on the target at iteration 954)."""
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, (50, 2))
    model = SNGPRegressor(max_iterations=2000, random_state=3, genes=1, time_limit=None, target_fitness=1e-20)
    return model.fit(X, X[:, 0] ** 2 + X[:, 1]), X


def test_sympy_and_latex_of_an_exact_fit(exact):
    import sympy

    model, _ = exact
    assert model.result_.stopped_by == "target" and model.fitness_ == 0.0
    x0, x1 = sympy.symbols("x0 x1", real=True)
    e = model.sympy()
    assert sympy.simplify(e - (x0**2 + x1)) == 0
    assert e.free_symbols == {x0, x1}
    assert model.latex() == "x_{0}^{2} + x_{1}"
    assert model.sympy(simplify=True) == x0**2 + x1


def test_casadi_and_c_of_an_exact_fit(exact, tmp_path):
    import ctypes
    import shutil
    import subprocess

    import casadi

    model, X = exact
    F = model.casadi()
    assert isinstance(F, casadi.Function) and F.name() == "model" and F.size_in(0) == (2, 1)
    got = np.array([float(F(x)) for x in X[:5]])
    np.testing.assert_allclose(got, X[:5, 0] ** 2 + X[:5, 1], rtol=1e-15)
    # differentiable: the gradient of x0² + x1 is (2·x0, 1)
    x = casadi.SX.sym("x", 2)
    J = casadi.Function("J", [x], [casadi.jacobian(model.casadi(kind="MX", name="m")(x), x)])
    np.testing.assert_allclose(np.array(J([0.3, -0.7])), [[0.6, 1.0]], rtol=1e-15)
    src = model.c(name="f")
    assert "double f(const double *x)" in src
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    (tmp_path / "f.c").write_text(src)
    subprocess.run([cc, "-O0", "-shared", "-fPIC", "-o", str(tmp_path / "f.so"), str(tmp_path / "f.c"), "-lm"],
                   check=True)
    f = ctypes.CDLL(str(tmp_path / "f.so")).f
    f.restype, f.argtypes = ctypes.c_double, [ctypes.POINTER(ctypes.c_double)]
    for row in X[:5]:
        assert f((ctypes.c_double * 2)(*row)) == model.predict(row[None, :])[0]


def test_sympy_of_a_multigene_fit_is_the_truth_up_to_round_off():
    import sympy

    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, (50, 2))
    model = SNGPRegressor(max_iterations=100, random_state=0, time_limit=None, target_fitness=1e-20)
    e = model.fit(X, X[:, 0] ** 2 + X[:, 1]).sympy()
    # least squares leaves coefficients like 1.0 and 1e-16: rounded to 9 digits, the model is the truth
    rounded = e.xreplace({c: sympy.Float(round(float(c), 9)) for c in e.atoms(sympy.Float)})
    x0, x1 = sympy.symbols("x0 x1", real=True)
    assert sympy.simplify(sympy.nsimplify(rounded) - (x0**2 + x1)) == 0


def test_the_exports_refuse_an_unfitted_regressor():
    from casadi_sngp.sngp import NotFittedError

    for method in ("sympy", "latex", "casadi", "c"):
        with pytest.raises(NotFittedError, match="not fitted yet: call fit"):
            getattr(SNGPRegressor(), method)()


@pytest.mark.slow
def test_sngp_loads_no_export_code_until_an_export_is_asked_for():
    import subprocess
    import sys

    code = (
        "import sys, numpy as np\n"
        "from casadi_sngp.sngp import SNGPRegressor\n"
        "X = np.random.default_rng(0).uniform(size=(20, 2))\n"
        "m = SNGPRegressor(max_iterations=20, random_state=0).fit(X, X[:, 0])\n"
        "before = 'casadi_sngp.export' in sys.modules\n"
        "m.latex()\n"
        "print(before, 'casadi_sngp.export' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True"]
