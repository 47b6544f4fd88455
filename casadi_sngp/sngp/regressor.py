"""``SNGPRegressor``: symbolic regression with the SNGP engine, scikit-learn style.

The fitness is the MSE, by default with linear scaling (Keijzer): the engine evolves the *shape* P and
the regressor's model is ``a + b·P`` with the closed-form least-squares ``a, b`` of the best node;
``expression_`` contains that scaling as ``const``/``mul``/``add`` nodes, so every export of
``expression_`` is the complete model. The export functions take the fitted regressor itself
(``casadi_sngp.export.to_latex(regressor)``, ``to_sympy``, ``to_c``, ``to_casadi``, ``to_numpy``).
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from .._checks import check_finite, check_kwargs, check_positive_int
from .config import SNGPConfig
from .constants import optimize_constants, tune_constants, tuning_seed
from .engine import SNGP, SNGPResult
from .expression import Expression, ExprNode
from .fitness import MSEFitness
from .primitives import HEAD_FUNCTIONS, TAIL_FUNCTIONS

__all__ = ["SNGPRegressor"]


class SNGPRegressor:
    """Symbolic regressor (``fit``/``predict``/``score``) on top of :class:`~casadi_sngp.sngp.SNGP`.

    Parameters (keyword-only; stored as given, validated in :meth:`fit`, which runs the engine on
    :meth:`sngp_config`, their :class:`~casadi_sngp.sngp.config.SNGPConfig`):
    ``population_size`` (L, every node incl. terminals), ``head_fraction``, ``max_iterations``,
    ``time_limit`` (s), ``target_fitness`` (stop when the training (scaled) MSE ≤ it), ``linear_scaling``,
    ``constants`` (None → engine default), ``functions`` (tail function set, None → SPEC F_s),
    ``head_functions`` (None → SPEC F_e), ``mutations_per_iteration``, ``move_best``, ``selection``,
    ``genes`` and ``gene_penalty`` (multi-gene output, :mod:`.multigene`: the model is the least-squares
    combination of up to ``genes`` evolved nodes, default 8 — chosen on training data, see bench/README;
    1: one node with linear scaling, the engine of the paper, where ``linear_scaling`` applies),
    ``tune_constants`` (rounds of hill climbing on the evolved shape's constants on the same fitness,
    after the search, then the scaling refitted; 0: off), ``optimize_constants`` (Levenberg–Marquardt
    iterations on the constants of the finished model, ``expression_``, for the training MSE, through
    CasADi derivatives — :func:`~casadi_sngp.sngp.constants.optimize_constants`; kept only if the MSE
    drops; 0: off), ``random_state``, ``progress``, ``callback``.

    Fitted attributes: ``expression_``, ``fitness_`` (training MSE), ``history_``, ``n_features_in_``,
    ``result_`` (the engine's :class:`SNGPResult`), ``scaling_`` (``(a, b)``, ``(0, 1)`` without scaling),
    ``constant_tuning_`` (the :class:`~casadi_sngp.sngp.constants.ConstantTuning` of the shape, or None).
    With ``genes`` > 1 ``expression_`` is the engine's whole model (``result_.best_expression``, genes in
    ``result_.gene_model``) and ``scaling_`` is ``(0, 1)``; ``fitness_`` is always the training MSE of
    ``expression_``. ``constant_optimisation_``: the Levenberg–Marquardt result (None when off); when it
    moved the constants, ``scaling_`` is the search's scaling, not the constants in ``expression_``.
    """

    def __init__(
        self,
        *,
        population_size: int = 200,
        head_fraction: float = 0.5,
        max_iterations: int = 5000,
        time_limit: float | None = 300.0,
        target_fitness: float | None = None,
        linear_scaling: bool = True,
        constants: Sequence[float] | None = None,
        functions: Sequence[str] | None = None,
        head_functions: Sequence[str] | None = None,
        mutations_per_iteration: int = 1,
        move_best: str | None = None,
        selection: str = "depthwise",
        genes: int = 8,
        gene_penalty: float = 0.1,
        tune_constants: int = 0,
        optimize_constants: int = 0,
        random_state: int | None = None,
        progress: bool = False,
        callback: Callable[[int, float], bool] | None = None,
        **unknown,
    ):
        check_kwargs(unknown, self._PARAMS, "SNGPRegressor")  # did-you-mean for misspelt parameters
        self.population_size = population_size
        self.head_fraction = head_fraction
        self.max_iterations = max_iterations
        self.time_limit = time_limit
        self.target_fitness = target_fitness
        self.linear_scaling = linear_scaling
        self.constants = constants
        self.functions = functions
        self.head_functions = head_functions
        self.mutations_per_iteration = mutations_per_iteration
        self.move_best = move_best
        self.selection = selection
        self.genes = genes
        self.gene_penalty = gene_penalty
        self.tune_constants = tune_constants
        self.optimize_constants = optimize_constants
        self.random_state = random_state
        self.progress = progress
        self.callback = callback

    _PARAMS = (
        "population_size", "head_fraction", "max_iterations", "time_limit", "target_fitness",
        "linear_scaling", "constants", "functions", "head_functions", "mutations_per_iteration",
        "move_best", "selection", "genes", "gene_penalty", "tune_constants", "optimize_constants", "random_state", "progress", "callback",
    )

    # scikit-learn compatibility (no sklearn import needed)
    def get_params(self, deep: bool = True) -> dict:
        return {k: getattr(self, k) for k in self._PARAMS}

    def set_params(self, **params) -> "SNGPRegressor":
        check_kwargs(params, self._PARAMS, "SNGPRegressor.set_params")
        for k, v in params.items():
            setattr(self, k, v)
        return self

    def __repr__(self) -> str:
        changed = {k: v for k, v in self.get_params().items() if v != type(self)().get_params()[k]}
        return f"SNGPRegressor({', '.join(f'{k}={v!r}' for k, v in changed.items())})"

    # ------------------------------------------------------------------------------------------------
    @staticmethod
    def _check_X(X, n_features: int | None = None) -> np.ndarray:
        X = np.asarray(X, dtype=float)
        if X.ndim != 2:
            raise ValueError(
                f"X must be a 2-D array (n_samples, n_features); got shape {X.shape}"
                + (" — reshape a single feature with X.reshape(-1, 1)" if X.ndim == 1 else "")
            )
        if X.shape[0] < 1 or X.shape[1] < 1:
            raise ValueError(f"X must have at least one sample and one feature; got shape {X.shape}")
        if n_features is not None and X.shape[1] != n_features:
            raise ValueError(f"X has {X.shape[1]} features, but the regressor was fitted with {n_features}")
        check_finite(X, "X")
        return X

    def sngp_config(self) -> SNGPConfig:
        """The engine settings of these parameters (validated: ``ValueError`` for a bad one)."""
        functions = TAIL_FUNCTIONS if self.functions is None else self.functions
        # the regressor names the tail set ``functions``: its own two checks say so
        if isinstance(functions, str):
            raise ValueError(f"functions must be a sequence of names, not the string {functions!r}")
        if len(list(functions)) == 0:
            raise ValueError("functions is empty: the tail needs at least one function")
        settings = dict(
            population_size=self.population_size,
            head_fraction=self.head_fraction,
            head_functions=HEAD_FUNCTIONS if self.head_functions is None else self.head_functions,
            tail_functions=functions,
            max_iterations=self.max_iterations,
            time_limit=self.time_limit,
            target_fitness=self.target_fitness,
            mutations_per_iteration=self.mutations_per_iteration,
            move_best=self.move_best,
            selection=self.selection,
            genes=self.genes,
            gene_penalty=self.gene_penalty,
            tune_constants=self.tune_constants,
        )
        if self.constants is not None:
            settings["constants"] = self.constants
        return SNGPConfig(**settings)

    def fit(self, X, y) -> "SNGPRegressor":
        X = self._check_X(X)
        y = np.asarray(y, dtype=float)
        if y.ndim == 2 and y.shape[1] == 1:
            y = y[:, 0]
        if y.ndim != 1:
            raise ValueError(f"y must be 1-D (n_samples,); got shape {y.shape}")
        if y.shape[0] != X.shape[0]:
            raise ValueError(f"X and y have different numbers of samples: {X.shape[0]} vs {y.shape[0]}")
        check_finite(y, "y")
        if not isinstance(self.linear_scaling, (bool, np.bool_)):
            raise ValueError(f"linear_scaling must be True or False; got {self.linear_scaling!r}")
        config = self.sngp_config()
        lm_iterations = check_positive_int(self.optimize_constants, "optimize_constants", minimum=0)
        engine = SNGP(config, random_state=self.random_state, callback=self.callback, progress=self.progress)
        engine.sizes(X.shape[1])  # L too small for the terminals -> ValueError before any work
        fitness = MSEFitness(y, linear_scaling=bool(self.linear_scaling))
        result = engine.run(X, fitness)
        if config.genes > 1:
            self._fit_multigene(X, y, config, result)
        else:
            self._fit_single(X, config, fitness, result)
        self.constant_optimisation_ = None
        if lm_iterations:
            self.constant_optimisation_ = optimize_constants(self.expression_, X, y, iterations=lm_iterations)
            if self.constant_optimisation_.expression is not self.expression_:
                self.expression_ = self.constant_optimisation_.expression
                self.fitness_ = self.constant_optimisation_.fitness_after
        self.result_: SNGPResult = result
        self.history_ = result.history
        self.n_features_in_ = X.shape[1]
        return self

    def _fit_single(self, X, config: SNGPConfig, fitness: MSEFitness, result: SNGPResult) -> None:
        shape, best = result.best_expression, float(result.best_fitness)
        self.constant_tuning_ = None
        if config.tune_constants:
            # tune the evolved shape on the search's own fitness (with linear scaling, a and b stay closed-form)
            tuning = tune_constants(shape, X, fitness, rounds=config.tune_constants, seed=tuning_seed(self.random_state))
            self.constant_tuning_ = tuning
        tuned = self.constant_tuning_ is not None and self.constant_tuning_.expression is not shape
        if tuned:
            shape, best = self.constant_tuning_.expression, self.constant_tuning_.fitness_after
        out = shape.evaluate(X) if tuned else result.population.outputs[result.best_index]
        if self.linear_scaling:
            expression, a, b = linearly_scaled(shape, out, fitness)
        else:
            expression, a, b = shape, 0.0, 1.0
        self.scaling_ = (a, b)
        self.expression_: Expression = expression
        self.fitness_ = best

    def _fit_multigene(self, X, y, config: SNGPConfig, result: SNGPResult) -> None:
        # the engine's model is already complete (intercept + coefficients): no separate scaling
        model = result.best_expression
        plain = MSEFitness(y)
        self.constant_tuning_ = None
        if config.tune_constants:
            self.constant_tuning_ = tune_constants(model, X, plain, rounds=config.tune_constants,
                                                   seed=tuning_seed(self.random_state))
            model = self.constant_tuning_.expression
        self.scaling_ = (0.0, 1.0)
        self.expression_ = model
        self.fitness_ = float(plain.explicit(model.evaluate(X)[None, :])[0])

    def _check_fitted(self) -> None:
        if not hasattr(self, "expression_"):
            raise ValueError("this SNGPRegressor is not fitted yet: call fit(X, y) first")

    def predict(self, X) -> np.ndarray:
        self._check_fitted()
        X = self._check_X(X, self.n_features_in_)
        return self.expression_.evaluate(X)

    def score(self, X, y) -> float:
        """Coefficient of determination R² of ``predict(X)`` against ``y``."""
        y = np.asarray(y, dtype=float).ravel()
        p = self.predict(X)
        if y.shape != p.shape:
            raise ValueError(f"y must have {p.shape[0]} values; got shape {y.shape}")
        ss_res = float(np.sum((y - p) ** 2))
        ss_tot = float(np.sum((y - y.mean()) ** 2))
        if ss_tot == 0.0:
            return 1.0 if ss_res == 0.0 else 0.0
        return 1.0 - ss_res / ss_tot


def linearly_scaled(shape: Expression, outputs: np.ndarray, fitness: MSEFitness) -> tuple[Expression, float, float]:
    """``a + b·shape`` with the least-squares ``a, b`` of ``fitness`` for ``shape``'s ``outputs``; and a, b."""
    a, b = fitness.scaling(np.asarray(outputs)[None, :])
    a, b = float(a[0]), float(b[0])
    return _scaled(shape, a, b), a, b


def _scaled(expr: Expression, a: float, b: float) -> Expression:
    """``a + b·expr`` as an Expression (no extra nodes when a = 0 and b = 1)."""
    if a == 0.0 and b == 1.0:
        return expr
    nodes = list(expr.nodes)
    root = len(nodes) - 1
    if b == 0.0:
        return Expression((ExprNode("const", value=a),), expr.variables)
    if b != 1.0:
        nodes.append(ExprNode("const", value=b))
        nodes.append(ExprNode("mul", (len(nodes) - 1, root)))
        root = len(nodes) - 1
    if a != 0.0:
        nodes.append(ExprNode("const", value=a))
        nodes.append(ExprNode("add", (root, len(nodes) - 1)))
    return Expression(tuple(nodes), expr.variables)
