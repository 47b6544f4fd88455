"""The `Plant`: a CasADi ODE, its discrete transition with wrap/clip rules, the reward and the action set.

A plant is a frozen description (names, bounds, parameters) plus CasADi functions built once from SX
symbols:

* ``ode``: ẋ = F(x, u), a ``casadi.Function`` (None for a plant given as a discrete map);
* ``transition``: x' = f(x, u) over one sampling period — fixed-step RK4 with ``substeps`` finite
  elements, expanded to SX, or a discrete map given as such (``make_plant(transition=...)``, e.g.
  Gymnasium's semi-implicit Euler), with the boundary rules applied (wrap, clip, or clip-and-stop);
* ``reward_function``: r(x, u, x') — both benchmarks use the next state only, but the signature leaves
  room for rewards that penalise the input;
* ``terminal_function``: terminal(x) -> 1.0 or 0.0, the plant's terminal set (None: episodes never
  end), see "Terminal sets" below.

``step(X, U)`` evaluates the transition on a batch of rows; ``step_all(X, actions)`` on every state
under every candidate action, shape (n, M, n_x) — what value functions, proxies and policies rank
actions by; ``reward`` / ``reward_all`` likewise. Each has an ``*_unchecked`` variant without input
validation for inner loops; ``is_terminal(X)`` says which states are terminal. How a batch is
evaluated (CasADi's virtual machine or compiled C, see
:data:`casadi_sngp.plants.compiled.JIT`) is the business of the plant's :class:`CompiledFunctions`
(``plant.compiled``), which holds the mapped and compiled functions. This module is the bottom layer:
it imports no value, proxy, policy or experiment code.

**Terminal sets (episodes that end).** ``make_plant(terminal=...)`` declares a set of states where an
episode ends (MountainCar's goal, a fallen pole): a CasADi predicate of the state, x -> an SX expression
(or a ``casadi.Function`` of the one input x), > 0.5 meaning terminal. It must be Boolean-like: its
value is exactly 0 or 1 (a comparison, ``logic_and``/``logic_or``, or ``if_else(c, 1, 0)``), which
:func:`make_plant` checks on the corners, edge midpoints and centre of the state box (all 3^n_x of
them for n_x <= 6) and on 256 seeded uniform states; any other value, or a NaN, is a one-line
``ValueError``. The set is **absorbing**: the step that reaches it earns its reward r(x, u, x'), and
nothing follows: no reward after it, V̂ = 0 on it (no separate terminal reward: a bonus for arriving is
part of the reward of the arriving step, which sees x'). Fuzzy V-iteration fixes θ = 0 at terminal grid
states and gives a transition into the set no γV̂; the Bellman right-hand side is
RHS(x, u) = r + γ (1 − terminal(f(x, u))) V̂(f(x, u)) (0 from a terminal x); a simulation stops at the
first terminal state, the horizon remaining the truncation; the C controller returns 2 for a terminal
state and :mod:`casadi_sngp.envs` reports ``terminated``. A plant without a terminal set behaves, and
fingerprints, exactly as before.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from .._checks import as_batch, check_finite, check_number, check_positive_int
from .._names import check_names
from .compiled import CompiledFunctions

__all__ = ["BOUNDARY_RULES", "NonFiniteError", "Plant", "make_plant", "rk4_transition", "TERMINAL_CHECK_STATES"]

#: boundary rules per state dimension: wrap into [lo, hi); clip to [lo, hi]; clip and set a velocity to 0
BOUNDARY_RULES = ("wrap", "clip", "stop")

#: relative slack when checking that actions lie inside their bounds
_ACTION_TOL = 1e-9

#: seeded uniform states (besides the box's corners, edge midpoints and centre) on which make_plant
#: checks that a terminal predicate is Boolean-like
TERMINAL_CHECK_STATES = 256

class NonFiniteError(ValueError):
    """A plant's model (ODE, discrete map or reward) gave NaN or inf.

    The message names the state and action (and, for a reward, the next state) of the first row where
    it happened.
    """


#: most RK4 steps per sampling period :func:`make_plant` takes (each is unrolled into the transition's
#: graph, which is built once: 1000 steps take about 2 s (10 000 about 20 s), 10**9 would never finish)
MAX_SUBSTEPS = 1000


def rk4_transition(ode: ca.Function, ts: float, substeps: int) -> ca.Function:
    """Fixed-step RK4 over ``ts`` with ``substeps`` equal steps, as an SX ``casadi.Function`` (x, u) -> x'.

    Equivalent to ``casadi.integrator(..., 'rk', ...)`` with ``number_of_finite_elements=substeps``,
    written out so the result is a plain SX expression graph (fast to map, easy to differentiate).

    Parameters
    ----------
    ode : casadi.Function
        ẋ = F(x, u), inputs x (n_x) and u (n_u).
    ts : float
        The period integrated over.
    substeps : int
        The number of equal RK4 steps.

    Returns
    -------
    casadi.Function
        ``rk4(x, u) -> x_next``.
    """
    nx = ode.size1_in(0)
    nu = ode.size1_in(1)
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", nu)
    h = ts / substeps
    xk = x
    for _ in range(substeps):
        k1 = ode(xk, u)
        k2 = ode(xk + h / 2 * k1, u)
        k3 = ode(xk + h / 2 * k2, u)
        k4 = ode(xk + h * k3, u)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("rk4", [x, u], [xk], ["x", "u"], ["x_next"])


@dataclass(frozen=True, eq=False)
class Plant:
    """A benchmark or user plant: a frozen model plus the cache that evaluates it.

    Build one with :func:`make_plant` (or the factories ``pendulum()``, ``magman()``,
    ``gym_pendulum()``); the fields below are what it was built from. Plants compare and hash by
    identity. ``compiled``, the :class:`~casadi_sngp.plants.compiled.CompiledFunctions` that holds the
    mapped and compiled evaluators, is no part of the model: a pickled plant arrives with an empty one.
    """

    name: str
    state_names: tuple[str, ...]
    action_names: tuple[str, ...]
    state_lower: np.ndarray
    state_upper: np.ndarray
    boundary: tuple[str, ...]
    #: for each "stop" dimension, the index of the state set to 0 when the bound is hit (else -1)
    stop_velocity: tuple[int, ...]
    action_lower: np.ndarray
    action_upper: np.ndarray
    #: the discrete action set U, shape (M, n_u)
    actions: np.ndarray
    goal: np.ndarray
    ts: float
    #: RK4 steps per period (1 for a plant given as a discrete map)
    substeps: int
    #: ẋ = F(x, u); None for a plant given as a discrete map (``make_plant(transition=...)``)
    ode: ca.Function | None
    #: x, u -> x' before the boundary rules (RK4 of ``ode``, or the given discrete map)
    raw_transition: ca.Function
    transition: ca.Function
    reward_function: ca.Function
    #: physical parameters (for provenance: saved with every artifact)
    params: Mapping[str, float]
    #: defaults of later pipeline stages for this plant (V-iteration gamma, grid, epsilon, horizon ...)
    defaults: Mapping[str, Any] = field(default_factory=dict)
    #: (x, u, x_next, s) -> r: the reward with its kinks rounded off over a width scaled by s >= 0 (s = 0
    #: is the reward itself), for gradient-based optimal control; None when the reward is smooth already
    smooth_reward_function: ca.Function | None = None
    #: x -> 1.0 (terminal) or 0.0: the plant's absorbing terminal set (see the module docstring); None
    #: when episodes never end
    terminal_function: ca.Function | None = None
    #: the evaluators of ``transition`` and ``reward_function`` built so far (an execution cache, not
    #: part of the model: not compared, not hashed, not copied by ``dataclasses.replace``; pickled empty)
    compiled: CompiledFunctions = field(default_factory=CompiledFunctions, init=False, repr=False,
                                        compare=False, hash=False)

    def __post_init__(self):
        from .._names import check_plant_name  # the name is a folder's (runs/<name>): never a path

        check_plant_name(self.name)
        _check_plant_names(self.state_names, self.action_names)

    # ----------------------------------------------------------------- sizes
    @property
    def n_states(self) -> int:
        """n_x, the number of states."""
        return len(self.state_names)

    @property
    def n_actions(self) -> int:
        """n_u, the number of action components."""
        return len(self.action_names)

    @property
    def span(self) -> np.ndarray:
        """``state_upper - state_lower``, shape (n_x,)."""
        return self.state_upper - self.state_lower

    @property
    def initial_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper), each shape (n_x,): the box episodes start in, drawn uniformly
        (:func:`~casadi_sngp.experiment.simulate.sample_initial_states`, the envs' ``reset``). The plant's
        ``defaults["initial_states"]`` (one (low, high) per state, e.g. a Gymnasium env's reset
        distribution), else the whole domain."""
        box = self.defaults.get("initial_states")
        if box is None:
            return self.state_lower, self.state_upper
        box = np.asarray(box, dtype=float)
        return box[:, 0].copy(), box[:, 1].copy()

    def check_states(self, X, name: str = "X") -> np.ndarray:
        """States as a finite float batch of shape (n, n_x) (one state is a batch of one).

        Parameters
        ----------
        X : array_like
            One state (n_x,) or states (n, n_x).
        name : str
            The argument's name in the error message.

        Returns
        -------
        numpy.ndarray
            Shape (n, n_x).
        """
        return as_batch(X, self.n_states, name)

    def check_actions(self, U, name: str = "U") -> np.ndarray:
        """Actions as a finite float batch of shape (n, n_u), inside the action bounds (a relative
        slack of 1e-9).

        Parameters
        ----------
        U : array_like
            One action (n_u,) or actions (n, n_u).
        name : str
            The argument's name in the error message.

        Returns
        -------
        numpy.ndarray
            Shape (n, n_u).
        """
        U = as_batch(U, self.n_actions, name)
        slack = _ACTION_TOL * np.maximum(1.0, np.abs(self.action_upper - self.action_lower))
        below = U < self.action_lower - slack
        above = U > self.action_upper + slack
        if below.any() or above.any():
            i, j = np.argwhere(below | above)[0]
            raise ValueError(
                f"{name}[{i}, {j}] = {U[i, j]:g} is outside the bounds of action "
                f"{self.action_names[j]!r}: [{self.action_lower[j]:g}, {self.action_upper[j]:g}]"
            )
        return U

    def _pair(self, X, U):
        X = self.check_states(X)
        U = self.check_actions(U)
        if X.shape[0] != U.shape[0]:
            if U.shape[0] == 1:
                U = np.repeat(U, X.shape[0], axis=0)
            else:
                raise ValueError(f"X and U must have the same number of rows; got {X.shape[0]} and {U.shape[0]}")
        return X, U

    def _evaluate(self, fn: ca.Function, n_out: int, *args: np.ndarray) -> np.ndarray:
        """``fn`` mapped over the rows of ``args``; returns (n, n_out) (see :class:`CompiledFunctions`)."""
        return self.compiled.evaluate(fn, n_out, *args)

    def step_unchecked(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """:meth:`step` without input validation, for inner loops that already hold valid arrays.

        Parameters
        ----------
        X : numpy.ndarray
            States, shape (n, n_x).
        U : numpy.ndarray
            Actions, shape (n, n_u).

        Returns
        -------
        numpy.ndarray
            Next states, shape (n, n_x).

        Raises
        ------
        NonFiniteError
            If the model gives a NaN or inf for any row (the boundary rules never hide one).
        """
        out = self._evaluate(self.transition, self.n_states, X, U)
        if not np.isfinite(out).all():  # one check per batch; rows are searched only on failure
            self._nonfinite("transition", "next state", out, X, U)
        return out

    def _nonfinite(self, what: str, result: str, out: np.ndarray, *args: np.ndarray) -> None:
        """Raise ``NonFiniteError`` naming the inputs of the first row of ``out`` that is not finite."""
        bad = out.reshape(out.shape[0], -1)
        i = int(np.flatnonzero(~np.isfinite(bad).all(axis=1))[0])
        # an argument may be a single row broadcast over the batch
        rows = [np.atleast_2d(np.asarray(a, dtype=float)) for a in args]
        x, u = (r[min(i, r.shape[0] - 1)] for r in rows[:2])
        value = _named(self.state_names, bad[i]) if bad.shape[1] == self.n_states else f"{float(bad[i, 0])!r}"
        after = f" (next state {_named(self.state_names, rows[2][min(i, rows[2].shape[0] - 1)])})" if len(rows) > 2 else ""
        raise NonFiniteError(f"plant {self.name!r}: the {what} gives a non-finite {result} {value} at "
                             f"{self.describe(x, u)}{after}")

    def is_terminal_unchecked(self, X: np.ndarray) -> np.ndarray:
        """:meth:`is_terminal` without input validation, for inner loops.

        Parameters
        ----------
        X : numpy.ndarray
            States, shape (n, n_x).

        Returns
        -------
        numpy.ndarray of bool
            Shape (n,); all False for a plant without a terminal set.
        """
        if self.terminal_function is None or X.shape[0] == 0:
            return np.zeros(X.shape[0], dtype=bool)
        return self._evaluate(self.terminal_function, 1, X).reshape(X.shape[0]) > 0.5

    def is_terminal(self, X) -> np.ndarray:
        """Which states are in the plant's terminal set (``terminal_function(x) > 0.5``).

        Parameters
        ----------
        X : array_like
            States, (n, n_x) or one state (n_x,).

        Returns
        -------
        numpy.ndarray of bool
            Shape (n,); all False for a plant without a terminal set.
        """
        return self.is_terminal_unchecked(self.check_states(X))

    def describe(self, x, u) -> str:
        """``state {name: value, ...} under action {name: value, ...}`` of one state and action (for messages).

        Parameters
        ----------
        x : array_like
            One state, (n_x,).
        u : array_like
            One action, (n_u,).

        Returns
        -------
        str
            The values with 17 significant digits.
        """
        return f"state {_named(self.state_names, x)} under action {_named(self.action_names, u)}"

    def step(self, X, U) -> np.ndarray:
        """Next states f(X, U), the boundary rules applied.

        Parameters
        ----------
        X : array_like
            States, (n, n_x) or one state (n_x,).
        U : array_like
            Actions, (n, n_u); one action row is used for every state.

        Returns
        -------
        numpy.ndarray
            Next states, shape (n, n_x).
        """
        X, U = self._pair(X, U)
        return self.step_unchecked(X, U)

    def step_all_unchecked(self, X: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """:meth:`step_all` without input validation, for inner loops (policies, training sets) that
        already hold valid arrays.

        Parameters
        ----------
        X : numpy.ndarray
            States, shape (n, n_x).
        actions : numpy.ndarray
            Candidate actions, shape (M, n_u).

        Returns
        -------
        numpy.ndarray
            Shape (n, M, n_x).
        """
        n, M = X.shape[0], actions.shape[0]
        return self.step_unchecked(np.repeat(X, M, axis=0), np.tile(actions, (n, 1))).reshape(n, M, self.n_states)

    def step_all(self, X, actions) -> np.ndarray:
        """f(x, u) for every state under every candidate action, in one batched call of n·M rows.

        Parameters
        ----------
        X : array_like
            States, (n, n_x).
        actions : array_like
            Candidate actions, (M, n_u).

        Returns
        -------
        numpy.ndarray
            Shape (n, M, n_x); entry [i, j] is ``step(X[i], actions[j])``.
        """
        X = self.check_states(X)
        actions = self.check_actions(actions, "actions")
        return self.step_all_unchecked(X, actions)

    def reward_unchecked(self, X: np.ndarray, U: np.ndarray, X_next: np.ndarray) -> np.ndarray:
        """:meth:`reward` without input validation; ``X_next`` is required.

        Parameters
        ----------
        X, U, X_next : numpy.ndarray
            States (n, n_x), actions (n, n_u) and next states (n, n_x).

        Returns
        -------
        numpy.ndarray
            Rewards, shape (n,).

        Raises
        ------
        NonFiniteError
            If the reward is NaN or inf for any row.
        """
        out = self._evaluate(self.reward_function, 1, X, U, X_next)
        if not np.isfinite(out).all():
            self._nonfinite("reward", "reward", out, X, U, X_next)
        return out.reshape(X.shape[0])

    def reward_all_unchecked(self, X: np.ndarray, actions: np.ndarray, next_states: np.ndarray) -> np.ndarray:
        """:meth:`reward_all` without input validation; ``next_states`` is required.

        Parameters
        ----------
        X : numpy.ndarray
            States, shape (n, n_x).
        actions : numpy.ndarray
            Candidate actions, shape (M, n_u).
        next_states : numpy.ndarray
            Shape (n, M, n_x), as :meth:`step_all` gives them.

        Returns
        -------
        numpy.ndarray
            Shape (n, M).
        """
        n, M = X.shape[0], actions.shape[0]
        flat = next_states.reshape(n * M, self.n_states)
        return self.reward_unchecked(np.repeat(X, M, axis=0), np.tile(actions, (n, 1)), flat).reshape(n, M)

    def reward_all(self, X, actions, next_states=None) -> np.ndarray:
        """r(x, u, f(x, u)) for every state and candidate action.

        Parameters
        ----------
        X : array_like
            States, (n, n_x).
        actions : array_like
            Candidate actions, (M, n_u).
        next_states : array_like, optional
            Shape (n, M, n_x), e.g. from :meth:`step_all`: saves the transitions when at hand.

        Returns
        -------
        numpy.ndarray
            Shape (n, M).
        """
        X = self.check_states(X)
        actions = self.check_actions(actions, "actions")
        if next_states is None:
            next_states = self.step_all_unchecked(X, actions)
        else:
            next_states = self.check_next_states(next_states, X.shape[0], actions.shape[0])
        return self.reward_all_unchecked(X, actions, next_states)

    def check_next_states(self, next_states, n: int, M: int, name: str = "next_states") -> np.ndarray:
        """``next_states`` as a finite float array of shape (n, M, n_x), the layout of :meth:`step_all`.

        Parameters
        ----------
        next_states : array_like
            The array to check.
        n, M : int
            The expected numbers of states and of candidate actions.
        name : str
            The argument's name in the error message.

        Returns
        -------
        numpy.ndarray
            Shape (n, M, n_x).
        """
        arr = np.asarray(next_states, dtype=float)
        if arr.shape != (n, M, self.n_states):
            raise ValueError(f"{name} must have shape ({n}, {M}, {self.n_states}); got {np.shape(next_states)}")
        check_finite(arr, name)
        return arr

    def reward(self, X, U, X_next=None) -> np.ndarray:
        """r(x, u, x') for a batch.

        Parameters
        ----------
        X : array_like
            States, (n, n_x).
        U : array_like
            Actions, (n, n_u); one action row is used for every state.
        X_next : array_like, optional
            Next states, (n, n_x); f(X, U) when not given.

        Returns
        -------
        numpy.ndarray
            Rewards, shape (n,).
        """
        X, U = self._pair(X, U)
        X_next = self.step_unchecked(X, U) if X_next is None else self.check_states(X_next, "X_next")
        if X_next.shape[0] != X.shape[0]:
            raise ValueError(f"X and X_next must have the same number of rows; got {X.shape[0]} and {X_next.shape[0]}")
        return self.reward_unchecked(X, U, X_next)

    def project(self, X) -> np.ndarray:
        """Apply the boundary rules (wrap/clip/stop) to states, in NumPy (mirrors the CasADi transition).

        Parameters
        ----------
        X : array_like
            States, (..., n_x).

        Returns
        -------
        numpy.ndarray
            A projected copy of the same shape.
        """
        X = np.array(X, dtype=float, copy=True)
        for j, rule in enumerate(self.boundary):
            lo, hi = self.state_lower[j], self.state_upper[j]
            if rule == "wrap":
                X[..., j] = lo + np.mod(X[..., j] - lo, hi - lo)
            else:
                hit = (X[..., j] < lo) | (X[..., j] > hi)
                X[..., j] = np.clip(X[..., j], lo, hi)
                if rule == "stop":
                    X[..., self.stop_velocity[j]] = np.where(hit, 0.0, X[..., self.stop_velocity[j]])
        return X

    def __repr__(self) -> str:
        return (
            f"Plant({self.name!r}, states={self.state_names}, actions={self.action_names}, "
            f"Ts={self.ts:g}, |U|={len(self.actions)})"
        )


def _named(names, values) -> str:
    return "{" + ", ".join(f"{n}: {float(v):.17g}" for n, v in zip(names, values)) + "}"


def _check_plant_names(state_names, action_names) -> tuple[tuple[str, ...], tuple[str, ...]]:
    # names end up in SymPy, LaTeX, C and the expression strings of results: identifiers only
    states, actions = check_names(state_names, "state_names"), check_names(action_names, "action_names")
    check_names(states + actions, "state and action names")
    return states, actions


def _project_casadi(x: ca.SX, lower, upper, boundary, stop_velocity) -> ca.SX:
    comps = [x[j] for j in range(x.shape[0])]
    out = list(comps)
    # velocities are zeroed based on the raw position, so compute all hits first
    for j, rule in enumerate(boundary):
        lo, hi = float(lower[j]), float(upper[j])
        if rule == "wrap":
            period = hi - lo
            out[j] = comps[j] - period * ca.floor((comps[j] - lo) / period)
        else:
            out[j] = ca.fmin(ca.fmax(comps[j], lo), hi)
    for j, rule in enumerate(boundary):
        if rule == "stop":
            lo, hi = float(lower[j]), float(upper[j])
            hit = ca.logic_or(comps[j] < lo, comps[j] > hi)
            v = stop_velocity[j]
            out[v] = ca.if_else(hit, 0.0, out[v])
    # a clip would turn a NaN or inf from the model into a bound (a wrong state, no error): keep it
    # non-finite instead (× exactly 1 or NaN) so the batch check in step_unchecked catches it
    return ca.vertcat(*(ca.if_else(ca.fabs(c) < ca.inf, 1.0, np.nan) * o for c, o in zip(comps, out)))


def make_plant(
    *,
    name: str,
    ode: Callable[[ca.SX, ca.SX], ca.SX] | ca.Function | None = None,
    state_names: Sequence[str],
    action_names: Sequence[str],
    state_bounds: Sequence[tuple[float, float]],
    action_bounds: Sequence[tuple[float, float]],
    actions: Sequence[Sequence[float]] | np.ndarray,
    goal: Sequence[float],
    ts: float,
    reward: Callable[[ca.SX, ca.SX, ca.SX], ca.SX] | ca.Function,
    boundary: Sequence[str] | None = None,
    stop_velocity: Mapping[int, int] | None = None,
    substeps: int | None = None,
    params: Mapping[str, float] | None = None,
    defaults: Mapping[str, Any] | None = None,
    smooth_reward: Callable[[ca.SX, ca.SX, ca.SX, ca.SX], ca.SX] | None = None,
    transition: Callable[[ca.SX, ca.SX], ca.SX] | ca.Function | None = None,
    terminal: Callable[[ca.SX], ca.SX] | ca.Function | None = None,
) -> Plant:
    """Build a :class:`Plant` from an ODE written with CasADi operations.

    Give exactly one of ``ode`` (integrated by RK4 with ``substeps`` steps per period, default 10) and
    ``transition(x, u)``, a discrete map x' over one period ``ts`` written with CasADi operations (a
    plant defined by its update rule, such as Gymnasium's ``Pendulum-v1``; the boundary rules are
    applied after it, the plant's ``ode`` is None and ``substeps`` is 1).

    ``state_names`` and ``action_names`` must be distinct identifiers matching
    :data:`casadi_sngp._names.NAME_PATTERN` (``^[A-Za-z][A-Za-z0-9_]{0,31}$``), none a Python keyword or
    one of :data:`casadi_sngp._names.RESERVED_NAMES` (SymPy names such as ``exp``, ``E``, ``pi``).

    ``ode(x, u)`` and ``reward(x, u, x_next)`` receive SX column vectors and return SX expressions
    (or are ready ``casadi.Function``s with those inputs). ``boundary`` gives per state dimension
    "wrap", "clip" (default) or "stop"; a "stop" dimension needs ``stop_velocity[j]``, the state that is
    set to 0 when the bound is hit (a ball at a rail end). ``smooth_reward(x, u, x_next, s)``, for a
    reward with kinks (|·|), rounds them off over a width proportional to the scalar ``s`` and equals
    the reward at s = 0; optimal control (:mod:`casadi_sngp.experiment.optimal_control`) uses it.

    Parameters
    ----------
    name : str
        The plant's name (saved with every artifact; a run is checked against it).
    ode : callable or casadi.Function, optional
        ẋ = ode(x, u), integrated by RK4; give this or ``transition``.
    state_names, action_names : sequence of str
        One identifier per state and per action component.
    state_bounds, action_bounds : sequence of (float, float)
        (lo, hi) per state and per action component, finite with lo < hi.
    actions : array_like
        The discrete action set U, shape (M, n_u), inside the action bounds.
    goal : sequence of float
        The goal state, (n_x,).
    ts : float
        The sampling period, > 0.
    reward : callable or casadi.Function
        r = reward(x, u, x_next), a scalar.
    boundary : sequence of str, optional
        "wrap", "clip" or "stop" per state; default "clip" everywhere.
    stop_velocity : mapping of int to int, optional
        For each "stop" dimension j, the state set to 0 when the bound is hit.
    substeps : int, optional
        RK4 steps per period (default 10, at most :data:`MAX_SUBSTEPS`); only with ``ode``.
    params : mapping, optional
        Physical parameters, for provenance.
    defaults : mapping, optional
        Defaults of later pipeline stages for this plant (V-iteration gamma, grid, horizon ...);
        ``"initial_states"``, one (low, high) per state inside the state bounds, is the box episodes
        start in (default: the whole domain; see :attr:`Plant.initial_bounds`).
    smooth_reward : callable, optional
        The reward with its kinks rounded off over a width scaled by ``s``.
    transition : callable or casadi.Function, optional
        x' = transition(x, u), a discrete map over one period; give this or ``ode``.
    terminal : callable or casadi.Function, optional
        The absorbing terminal set: terminal(x), a scalar that is 1 on terminal states and 0 elsewhere
        (Boolean-like, checked; see the module docstring). Default: none, episodes never end.

    Returns
    -------
    Plant
        The frozen plant.
    """
    state_names, action_names = _check_plant_names(state_names, action_names)
    nx, nu = len(state_names), len(action_names)
    if nx == 0 or nu == 0:
        raise ValueError("a plant needs at least one state and one action")
    sb = np.asarray(state_bounds, dtype=float)
    ab = np.asarray(action_bounds, dtype=float)
    if sb.shape != (nx, 2):
        raise ValueError(f"state_bounds must be {nx} pairs (lo, hi); got shape {sb.shape}")
    if ab.shape != (nu, 2):
        raise ValueError(f"action_bounds must be {nu} pairs (lo, hi); got shape {ab.shape}")
    for what, b, names in (("state", sb, state_names), ("action", ab, action_names)):
        if not np.all(np.isfinite(b)) or np.any(b[:, 1] <= b[:, 0]):
            raise ValueError(f"{what} bounds must be finite with lo < hi; got {dict(zip(names, b.tolist()))}")
    ts = check_number(ts, "ts", minimum=0.0, strict_minimum=True)
    if (ode is None) == (transition is None):
        raise ValueError("give exactly one of ode (a continuous-time model) and transition (a discrete map)")
    if transition is not None and substeps is not None:
        raise ValueError("substeps applies to an ode only: a discrete transition is one map per period")
    # the RK4 default of 10 steps per period; a discrete map is evaluated once per period
    substeps = check_positive_int(10 if substeps is None else substeps, "substeps") if ode is not None else 1
    if substeps > MAX_SUBSTEPS:  # the RK4 graph unrolls every substep: 10**9 would never finish building
        raise ValueError(f"substeps must be at most {MAX_SUBSTEPS} (RK4 steps per sampling period, each "
                         f"unrolled into the transition's graph); got {substeps}")
    boundary = tuple(boundary) if boundary is not None else ("clip",) * nx
    if len(boundary) != nx or any(b not in BOUNDARY_RULES for b in boundary):
        raise ValueError(f"boundary must give one of {BOUNDARY_RULES} for each of the {nx} states; got {boundary}")
    stop_velocity = dict(stop_velocity or {})
    stop = []
    for j, rule in enumerate(boundary):
        if rule == "stop":
            v = stop_velocity.get(j)
            if v is None or not 0 <= v < nx or v == j:
                raise ValueError(f"state {state_names[j]!r} has boundary 'stop' but no valid stop_velocity index")
            stop.append(int(v))
        else:
            stop.append(-1)
    U = np.atleast_2d(np.asarray(actions, dtype=float))
    if U.ndim != 2 or U.shape[1] != nu or U.shape[0] < 1:
        raise ValueError(f"actions must have shape (M, {nu}); got {np.shape(actions)}")
    if np.any(U < ab[:, 0] - 1e-12) or np.any(U > ab[:, 1] + 1e-12):
        raise ValueError("every action of the discrete set must lie inside the action bounds")
    goal = np.asarray(goal, dtype=float)
    if goal.shape != (nx,):
        raise ValueError(f"goal must have {nx} entries; got shape {goal.shape}")

    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", nu)
    xn = ca.SX.sym("x_next", nx)
    if ode is not None:
        xdot = ode(x, u)
        ode_fn = ca.Function("ode", [x, u], [xdot], ["x", "u"], ["xdot"])
        if ode_fn.size1_out(0) != nx or ode_fn.size2_out(0) != 1:
            raise ValueError(f"ode must return a column of {nx} derivatives; got {ode_fn.size_out(0)}")
        raw = rk4_transition(ode_fn, float(ts), int(substeps))
    else:
        ode_fn = None
        raw = ca.Function("discrete", [x, u], [transition(x, u)], ["x", "u"], ["x_next"])
        if raw.size1_out(0) != nx or raw.size2_out(0) != 1:
            raise ValueError(f"transition must return a column of {nx} next states; got {raw.size_out(0)}")
    x_next = _project_casadi(raw(x, u), sb[:, 0], sb[:, 1], boundary, stop)
    transition = ca.Function("transition", [x, u], [x_next], ["x", "u"], ["x_next"])
    r = reward(x, u, xn)
    reward_fn = ca.Function("reward", [x, u, xn], [r], ["x", "u", "x_next"], ["r"])
    if reward_fn.numel_out(0) != 1:
        raise ValueError("reward must return a scalar")
    smooth_fn = None
    if smooth_reward is not None:
        s = ca.SX.sym("s")
        smooth_fn = ca.Function("smooth_reward", [x, u, xn, s], [smooth_reward(x, u, xn, s)], ["x", "u", "x_next", "s"], ["r"])
        if smooth_fn.numel_out(0) != 1:
            raise ValueError("smooth_reward must return a scalar")
    terminal_fn = None if terminal is None else _terminal_function(terminal, x, sb)
    defaults = dict(defaults or {})
    if defaults.get("initial_states") is not None:
        defaults["initial_states"] = _initial_box(defaults["initial_states"], sb, state_names)
    return Plant(
        name=name,
        state_names=state_names,
        action_names=action_names,
        state_lower=sb[:, 0].copy(),
        state_upper=sb[:, 1].copy(),
        boundary=boundary,
        stop_velocity=tuple(stop),
        action_lower=ab[:, 0].copy(),
        action_upper=ab[:, 1].copy(),
        actions=U.copy(),
        goal=goal.copy(),
        ts=float(ts),
        substeps=int(substeps),
        ode=ode_fn,
        raw_transition=raw,
        transition=transition,
        reward_function=reward_fn,
        params=dict(params or {}),
        defaults=defaults,
        smooth_reward_function=smooth_fn,
        terminal_function=terminal_fn,
    )


def _initial_box(box, bounds: np.ndarray, state_names) -> tuple[tuple[float, float], ...]:
    """``defaults["initial_states"]`` checked: one finite (low, high) per state, low ≤ high, inside the bounds."""
    try:
        b = np.asarray(box, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f'defaults["initial_states"] must be one (low, high) pair per state; got {box!r}') from None
    if b.shape != bounds.shape:
        raise ValueError(f'defaults["initial_states"] must be {bounds.shape[0]} (low, high) pairs, one per state; '
                         f"got shape {b.shape}")
    for (lo, hi), (blo, bhi), name in zip(b, bounds, state_names):
        if not (np.isfinite(lo) and np.isfinite(hi) and blo <= lo <= hi <= bhi):
            raise ValueError(f'defaults["initial_states"] of {name!r} must satisfy {blo:g} <= low <= high <= {bhi:g} '
                             f"(the state bounds); got ({lo:g}, {hi:g})")
    return tuple((float(lo), float(hi)) for lo, hi in b)


def _terminal_function(terminal, x: ca.SX, bounds: np.ndarray) -> ca.Function:
    """``terminal`` as the Function "terminal" x -> 0/1, checked for size and on the check states."""
    nx = x.shape[0]
    if isinstance(terminal, ca.Function):
        if terminal.n_in() != 1 or terminal.numel_in(0) != nx:
            raise ValueError(f"terminal must be a function of the state alone ({nx} values); got inputs "
                             f"{[terminal.size_in(i) for i in range(terminal.n_in())]}")
        if terminal.n_out() < 1:
            raise ValueError("terminal must return a scalar; got no output")
    elif not callable(terminal):
        raise TypeError(f"terminal must be a callable x -> SX expression or a casadi.Function; got {type(terminal).__name__}")
    try:
        if isinstance(terminal, ca.Function):
            expr = terminal.call([ca.reshape(x, terminal.size_in(0))])[0]
        else:
            expr = terminal(x)
        expr = ca.SX(expr)
        fn = ca.Function("terminal", [x], [expr], ["x"], ["terminal"])
    except (RuntimeError, NotImplementedError, TypeError, IndexError) as exc:
        # CasADi's own message is many lines; the likely cause is a symbol other than the state
        raise ValueError(f"terminal(x) failed on the symbolic state x of {nx} values (an index out of range, or a "
                         f"symbol other than x?): {type(exc).__name__}") from None
    if fn.numel_out(0) != 1:
        raise ValueError(f"terminal must return a scalar (1 if terminal, else 0); got shape {fn.size_out(0)}")
    X = _terminal_check_states(bounds)
    values = np.asarray(fn.map(X.shape[0])(X.T), dtype=float).ravel()
    bad = ~((values == 0.0) | (values == 1.0))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"terminal must be Boolean-like (exactly 0 or 1, e.g. a comparison or if_else(c, 1, 0)); "
                         f"got {float(values[i])!r} at x = {X[i].tolist()}")
    return fn


def _terminal_check_states(bounds: np.ndarray) -> np.ndarray:
    """The states a terminal predicate is checked on: the box's corners, edge midpoints and centre
    (3^n_x, for n_x <= 6) and :data:`TERMINAL_CHECK_STATES` seeded uniform states."""
    lo, hi = bounds[:, 0], bounds[:, 1]
    nx = len(lo)
    parts = []
    if nx <= 6:
        levels = np.stack([lo, (lo + hi) / 2, hi], axis=1)
        idx = np.stack([m.ravel() for m in np.meshgrid(*[np.arange(3)] * nx, indexing="ij")], axis=1)
        parts.append(levels[np.arange(nx), idx])
    # a fixed seed: the check, like the plant, is the same on every build
    parts.append(lo + np.random.default_rng(0).random((TERMINAL_CHECK_STATES, nx)) * (hi - lo))
    return np.vstack(parts)
