"""Single Node Genetic Programming (SNGP) with a partitioned population and incremental evaluation.

SPEC §5. The population is a linear array of ``L = population_size`` nodes (``L`` counts *every* node,
terminals included)::

    [ constants | variables | head (F_e, constant-valued) | tail (F_s, anything lower) ]

* terminals: the constants first, then one node per input variable;
* head: functions of ``head_functions`` (protected operators allowed) whose operands are constants or
  lower head nodes, so every head node is a constant; its value is stored as a scalar (and broadcast
  into the output matrix) and clamped to ``±HEAD_LIMIT`` — it is never NaN/inf;
* tail: functions of ``tail_functions`` whose operands may be any lower node (constants, variables, head,
  lower tail). The default tail set has no protected operator; ``sqrt`` is total as ``sqrt(|x|)``
  (see :mod:`.primitives`). A tail output that overflows gets fitness ``+inf``.

The ``L − n_terminals`` function nodes are split ``round(head_fraction · (L − n_terminals))`` head /
rest tail (at least one tail node). Every node is the root of an individual; each caches its output
over all samples (one row of a preallocated ``(L, n_samples)`` matrix) and its fitness.

One iteration: ``mutations_per_iteration`` times { depthwise selection of a node; *smut* (replace one
operand by another valid lower node); re-evaluate only that node and its dependents, in position order,
and their fitness in one batched fitness call }; then hill climbing: keep the group of changes iff the
population's best fitness did not get worse, else undo them exactly (operands, user lists, cached
outputs and fitness are restored bit for bit).

Operands (init and smut): a head node draws uniformly from the constants and the lower head nodes; a
tail node first draws a category uniformly among the non-empty ones of {variables, constant-valued
(constant terminals + head), lower tail nodes}, then a node uniformly within it (uniform over all lower
nodes would almost never pick one of the few variables). smut always picks an operand different from the
current one when another exists. Functions are fixed at initialisation (smut changes operands only).

Depthwise selection (Kubalík & Babuška 2015): a function node ``n`` is drawn uniformly; the
best-fitness node whose expression contains ``n`` (``n`` or one of its dependents; ties → lowest
position) is taken; the function nodes of that expression get their depth (longest path from the root,
root = 0); two are drawn uniformly (with replacement) and the deeper one is mutated (tie → first draw).
``selection="uniform"`` (any function node, as in Jackson's original SNGP) is available as an option.

Evaluation shortcuts (none changes a result, all are covered by the from-scratch tests): nodes whose
operands are all constant-valued — the head, and tail nodes that use no variable — are computed as
Python scalars (bitwise equal to the NumPy row kernels) and broadcast into their rows; an unchanged
constant does not propagate; a fitness may provide ``constant_fitness(values)`` for such nodes.

``move_best="left"|"right"`` (off by default): every ``move_interval`` iterations a compact copy of the
best expression (its head nodes and its tail nodes, order kept) overwrites the first (left) or the last
(right) positions of the head and of the tail region; the other nodes keep their operand *positions*
(their values may change). The move is subject to the same hill-climbing acceptance (the copy reproduces
the best node's output exactly, so it is normally accepted).

Determinism: everything random comes from one ``np.random.default_rng(random_state)``; the run is a pure
function of ``random_state`` (unless the time limit stops it).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from .._checks import check_finite, check_kwargs, check_positive_int
from .expression import Expression, ExprNode
from .primitives import (
    DIV_EPS,
    EXP_MAX,
    HEAD_FUNCTIONS,
    HEAD_LIMIT,
    LN_EPS,
    PRIMITIVES,
    TAIL_FUNCTIONS,
    get_primitive,
)

__all__ = ["SNGP", "SNGPResult", "Population", "DEFAULT_CONSTANTS"]

#: default constant terminals (the paper does not list its constants; the head builds others from these)
DEFAULT_CONSTANTS: tuple[float, ...] = (-1.0, 0.1, 0.5, 1.0, 2.0, 3.0, 10.0)

_CONST = -1
_VAR = -2
_MEMO_MAX = 1_000_000
_MISSING = object()


# ----------------------------------------------------------------------------------------------------
# kernels. Head kernels work on Python floats (the values are scalars); tail kernels write one row of
# the output matrix in place. Both reproduce the NumPy reference semantics of ``PRIMITIVES`` bit for bit
# (IEEE +,-,*,sqrt are exact in Python; sin/exp/log go through the same NumPy routines).
# ----------------------------------------------------------------------------------------------------


def _h_div(a, b):
    return a / b if abs(b) > DIV_EPS else 1.0


def _h_ln(a, b):
    return float(np.log(abs(a))) if abs(a) > LN_EPS else 0.0


_HEAD_KERNELS: dict[str, Callable[[float, float], float]] = {
    "add": lambda a, b: a + b,
    "sub": lambda a, b: a - b,
    "mul": lambda a, b: a * b,
    "div": _h_div,
    "square": lambda a, b: a * a,
    "cube": lambda a, b: a * a * a,
    "sqrt": lambda a, b: math.sqrt(abs(a)),
    "exp": lambda a, b: float(np.exp(min(a, EXP_MAX))),
    "sin": lambda a, b: float(np.sin(a)),
    "ln": _h_ln,
}


def _t_cube(o, a, b):
    np.multiply(a, a, out=o)
    np.multiply(o, a, out=o)


def _t_sqrt(o, a, b):
    np.abs(a, out=o)
    np.sqrt(o, out=o)


_TAIL_KERNELS: dict[str, Callable[[np.ndarray, np.ndarray, np.ndarray], object]] = {
    "add": lambda o, a, b: np.add(a, b, out=o),
    "sub": lambda o, a, b: np.subtract(a, b, out=o),
    "mul": lambda o, a, b: np.multiply(a, b, out=o),
    "square": lambda o, a, b: np.square(a, out=o),
    "cube": _t_cube,
    "sqrt": _t_sqrt,
    "sin": lambda o, a, b: np.sin(a, out=o),
}


def _head_kernel(name: str):
    if name in _HEAD_KERNELS:
        return _HEAD_KERNELS[name]
    prim = PRIMITIVES[name]
    if prim.arity == 1:
        return lambda a, b: float(prim.numpy(np.float64(a)))
    return lambda a, b: float(prim.numpy(np.float64(a), np.float64(b)))


def _tail_kernel(name: str):
    if name in _TAIL_KERNELS:
        return _TAIL_KERNELS[name]
    prim = PRIMITIVES[name]
    if prim.arity == 1:

        def k(o, a, b):
            o[...] = prim.numpy(a)

    else:

        def k(o, a, b):
            o[...] = prim.numpy(a, b)

    return k


# ----------------------------------------------------------------------------------------------------
# the population
# ----------------------------------------------------------------------------------------------------


@dataclass
class _Staged:
    node: int
    slot: int
    old: int
    new: int
    dirty: list
    fitness: np.ndarray
    #: new constant value (float) or None (row node) of every dirty node
    newv: dict
    #: dirty nodes computed as rows: staging rows [0, len(rows))
    rows: list


@dataclass
class Change:
    """Undo record of one smut (or move): everything needed to restore the population exactly."""

    node: int
    slot: int
    old: int
    new: int
    dirty: list[int]
    rows: np.ndarray
    fitness: np.ndarray
    #: previous constant values (float, or None for a row node) of the nodes that changed
    hval: dict
    #: for a move: full snapshot of (op, a0, a1, arity) instead of a single operand change
    structure: tuple | None = None


class Population:
    """The SNGP population: node structure, user (predecessor) lists, cached outputs and fitness.

    Public, read-mostly attributes: ``size`` (L), ``n_constants``, ``n_variables``, ``head_start``,
    ``tail_start`` (region boundaries: terminals ``[0, head_start)``, head ``[head_start, tail_start)``,
    tail ``[tail_start, L)``), ``constants``, ``variables`` (names), ``outputs`` (``(L, n_samples)``
    cache), ``fitness`` (``(L,)`` cache). Structure is kept in Python lists (faster than NumPy for the
    scalar accesses of the hot loop); :meth:`operands`, :meth:`users`, :meth:`op_name` read it.
    """

    def __init__(
        self,
        X: np.ndarray,
        fitness,
        *,
        constants: Sequence[float],
        variables: Sequence[str],
        n_head: int,
        n_tail: int,
        head_functions: Sequence[str],
        tail_functions: Sequence[str],
    ):
        self.X = X
        self.n_samples = X.shape[0]
        self.constants = tuple(float(c) for c in constants)
        self.variables = tuple(variables)
        self.n_constants = len(self.constants)
        self.n_variables = len(self.variables)
        self.head_start = self.n_constants + self.n_variables
        self.tail_start = self.head_start + n_head
        self.size = self.tail_start + n_tail
        self._fit = fitness
        self.head_functions = tuple(head_functions)
        self.tail_functions = tuple(tail_functions)
        names: list[str] = []
        for f in (*self.head_functions, *self.tail_functions):
            if f not in names:
                names.append(f)
        self._names = tuple(names)
        self._code = {n: i for i, n in enumerate(names)}
        self._arity_of = [PRIMITIVES[n].arity for n in names]
        self._hk = [_head_kernel(n) for n in names]
        self._tk = [_tail_kernel(n) for n in names]
        self._head_codes = [self._code[n] for n in self.head_functions]
        self._tail_codes = [self._code[n] for n in self.tail_functions]
        L = self.size
        self._op = [_CONST] * self.n_constants + [_VAR] * self.n_variables + [0] * (n_head + n_tail)
        self._a0 = [0] * L
        self._a1 = [0] * L  # unary nodes store a1 = a0 (kernels ignore it; keeps sweeps branch-free)
        self._ar = [0] * L
        self._users: list[list[int]] = [[] for _ in range(L)]
        #: constant value of every constant-valued node (constant terminals, head, tail nodes over
        #: constants only), None for the nodes that depend on a variable
        self._cv: list[float | None] = [None] * L
        self._cv[: self.n_constants] = list(self.constants)
        self.outputs = np.empty((L, self.n_samples))
        self.fitness = np.full(L, np.inf)
        for i, c in enumerate(self.constants):
            self.outputs[i].fill(c)
        for k in range(self.n_variables):
            self.outputs[self.n_constants + k] = X[:, k]
        self._stage_buf = np.empty((L, self.n_samples))
        #: fitness of head (constant) rows by value
        self._const_fit: dict[float, float] = {}
        #: a fitness that declares ``nonfinite_safe = True`` returns a non-finite value for every row
        #: containing NaN/inf, so the engine can skip its own scan of the rows
        self._scan_rows = not getattr(fitness, "nonfinite_safe", False)
        #: optional hook ``constant_fitness(values (k,)) -> (k,)``: fitness of constant rows (head nodes)
        self._cfit = getattr(fitness, "constant_fitness", None)
        self.evaluations = 0  # node evaluations (kernel calls) so far

    # ---------------------------------------------------------------- inspection
    def region(self, i: int) -> str:
        if i < self.n_constants:
            return "constant"
        if i < self.head_start:
            return "variable"
        if i < self.tail_start:
            return "head"
        return "tail"

    def op_name(self, i: int) -> str:
        c = self._op[i]
        return "const" if c == _CONST else "var" if c == _VAR else self._names[c]

    def operands(self, i: int) -> tuple[int, ...]:
        return (self._a0[i], self._a1[i])[: self._ar[i]]

    def users(self, i: int) -> tuple[int, ...]:
        """Nodes using ``i`` as an operand, one entry per operand slot (``x·x`` lists its user twice)."""
        return tuple(self._users[i])

    @property
    def best_index(self) -> int:
        return int(np.argmin(self.fitness))

    @property
    def best_fitness(self) -> float:
        return float(self.fitness.min())

    def valid_operand_count(self, i: int) -> int:
        if i < self.head_start:
            return 0
        if i < self.tail_start:
            return self.n_constants + (i - self.head_start)
        return i

    def valid_operand(self, i: int, k: int) -> int:
        """The ``k``-th valid operand position of node ``i`` (``0 <= k < valid_operand_count(i)``)."""
        if i < self.tail_start and k >= self.n_constants:
            return self.head_start + (k - self.n_constants)
        return k

    def valid_operands(self, i: int) -> np.ndarray:
        return np.array([self.valid_operand(i, k) for k in range(self.valid_operand_count(i))], dtype=int)

    def is_valid_operand(self, i: int, a: int) -> bool:
        if i < self.head_start:
            return False
        if i < self.tail_start:
            return 0 <= a < self.n_constants or self.head_start <= a < i
        return 0 <= a < i

    def dependents(self, i: int) -> list[int]:
        """``i`` and every node whose expression contains ``i``, in position order."""
        a0, a1 = self._a0, self._a1
        mark = bytearray(self.size)
        mark[i] = 1
        res = [i]
        for j in range(max(i + 1, self.head_start), self.size):
            if mark[a0[j]] or mark[a1[j]]:
                mark[j] = 1
                res.append(j)
        return res

    def nodes_of(self, i: int) -> list[int]:
        """The nodes of the expression rooted at ``i``, in position order."""
        mark = bytearray(self.size)
        mark[i] = 1
        a0, a1, ar = self._a0, self._a1, self._ar
        for j in range(i, self.head_start - 1, -1):
            if mark[j] and ar[j]:
                mark[a0[j]] = 1
                mark[a1[j]] = 1
        return [j for j in range(i + 1) if mark[j]]

    def expression_of(self, i: int) -> Expression:
        """The expression rooted at node ``i``: its sub-DAG, renumbered compactly, sharing preserved."""
        i = int(i)
        if not 0 <= i < self.size:
            raise ValueError(f"node index {i} out of range [0, {self.size})")
        nodes = self.nodes_of(i)
        new = {j: k for k, j in enumerate(nodes)}
        out = []
        for j in nodes:
            c = self._op[j]
            if c == _CONST:
                out.append(ExprNode("const", value=self.constants[j]))
            elif c == _VAR:
                out.append(ExprNode("var", var=j - self.n_constants))
            else:
                out.append(
                    ExprNode(
                        self._names[c],
                        tuple(new[a] for a in self.operands(j)),
                        head=j < self.tail_start,
                    )
                )
        return Expression(tuple(out), self.variables)

    def check(self) -> None:
        """Raise ``AssertionError`` if the structure is inconsistent (order, partition, user lists)."""
        L = self.size
        users: list[list[int]] = [[] for _ in range(L)]
        for j in range(L):
            c = self._op[j]
            if j < self.head_start:
                assert c == (_CONST if j < self.n_constants else _VAR), f"node {j}: terminal expected"
                assert self._ar[j] == 0
                continue
            assert c >= 0, f"node {j}: function expected"
            name = self._names[c]
            allowed = self.head_functions if j < self.tail_start else self.tail_functions
            assert name in allowed, f"node {j}: {name} not allowed in the {self.region(j)}"
            assert self._ar[j] == self._arity_of[c], f"node {j}: arity"
            if self._ar[j] == 1:
                assert self._a1[j] == self._a0[j]
            for a in self.operands(j):
                assert a < j, f"node {j}: operand {a} not lower"
                assert self.is_valid_operand(j, a), f"node {j} ({self.region(j)}): invalid operand {a}"
                users[a].append(j)
        for j in range(L):
            assert sorted(users[j]) == sorted(self._users[j]), f"node {j}: user list {self._users[j]} != {users[j]}"

    # ---------------------------------------------------------------- construction
    def set_node(self, i: int, op: str, operands: Sequence[int]) -> None:
        """Set function node ``i`` to ``op(*operands)`` (validated); call :meth:`evaluate_all` after."""
        if not self.head_start <= i < self.size:
            raise ValueError(f"node {i} is not a function node")
        allowed = self.head_functions if i < self.tail_start else self.tail_functions
        if op not in allowed:
            raise ValueError(f"{op!r} is not in the {self.region(i)} function set {allowed}")
        c = self._code[op]
        operands = [int(a) for a in operands]
        if len(operands) != self._arity_of[c]:
            raise ValueError(f"{op} takes {self._arity_of[c]} operands, got {len(operands)}")
        for a in operands:
            if not self.is_valid_operand(i, a):
                raise ValueError(f"node {a} is not a valid operand of {self.region(i)} node {i}")
        for a in self.operands(i):
            self._users[a].remove(i)
        self._op[i] = c
        self._ar[i] = len(operands)
        self._a0[i] = operands[0]
        self._a1[i] = operands[-1]
        for a in operands:
            self._users[a].append(i)

    def randomize(self, rng: np.random.Generator) -> None:
        """Random valid functions and operands for every function node."""
        for i in range(self.head_start, self.size):
            codes = self._head_codes if i < self.tail_start else self._tail_codes
            c = codes[int(rng.integers(len(codes)))]
            ops = [self.random_operand(i, rng) for _ in range(self._arity_of[c])]
            self.set_node(i, self._names[c], ops)

    # ---------------------------------------------------------------- evaluation
    def _eval(self, nodes: Sequence[int]) -> None:
        """Evaluate ``nodes`` (in position order) in place. A node whose operands are all
        constant-valued (constant terminals, head, constant tail nodes) is computed as a scalar and
        broadcast into its row (bitwise the same as the row computation); a head value is clamped."""
        out = self.outputs
        op, a0, a1, cv = self._op, self._a0, self._a1, self._cv
        hk, tk = self._hk, self._tk
        ts = self.tail_start
        for j in nodes:
            p, q = a0[j], a1[j]
            A, B = cv[p], cv[q]
            if j < ts:
                v = hk[op[j]](A, B)
                v = HEAD_LIMIT if v > HEAD_LIMIT else (-HEAD_LIMIT if v < -HEAD_LIMIT else v)
                cv[j] = v
                out[j].fill(v)
            elif A is not None and B is not None:
                v = hk[op[j]](A, B)
                cv[j] = v
                out[j].fill(v)
            else:
                tk[op[j]](out[j], out[p] if A is None else A, out[q] if B is None else B)
                cv[j] = None
        self.evaluations += len(nodes)

    def _fitness_of(self, rows: np.ndarray) -> np.ndarray:
        f = np.asarray(self._fit(rows), dtype=float)
        if f.shape != (rows.shape[0],):
            raise ValueError(f"fitness returned shape {f.shape}; expected ({rows.shape[0]},)")
        f = f.copy()
        f[~np.isfinite(f)] = np.inf
        if not self._scan_rows:
            return f
        s = rows.sum(axis=1)  # NaN/inf in a row makes its sum non-finite; a finite overflow is rechecked
        bad = ~np.isfinite(s)
        if bad.any():
            idx = np.flatnonzero(bad)
            f[idx[~np.isfinite(rows[idx]).all(axis=1)]] = np.inf
        return f

    def _constant_fitness(self, values: np.ndarray) -> np.ndarray:
        f = np.array(self._cfit(values), dtype=float).reshape(-1)
        if f.shape != values.shape:
            raise ValueError(f"constant_fitness returned shape {f.shape}; expected {values.shape}")
        f[~np.isfinite(f) | ~np.isfinite(values)] = np.inf
        return f

    def evaluate_all(self) -> None:
        """Evaluate every node from scratch into the caches (outputs and fitness)."""
        with np.errstate(all="ignore"):
            self._eval(range(self.head_start, self.size))
            self.fitness[:] = self._fitness_of(self.outputs)
            consts = [j for j in range(self.size) if self._cv[j] is not None]
            if self._cfit is not None and consts:
                self.fitness[consts] = self._constant_fitness(np.array([self._cv[j] for j in consts]))
        memo = self._const_fit
        for j in consts:
            v = self._cv[j]
            if not math.isfinite(v):
                self.fitness[j] = np.inf
            elif len(memo) < _MEMO_MAX:
                memo.setdefault(v, float(self.fitness[j]))

    def evaluate_from_scratch(self) -> tuple[np.ndarray, np.ndarray]:
        """Fresh ``(outputs, fitness)`` of every node, computed without touching the caches."""
        saved = self.outputs.copy(), self.fitness.copy(), list(self._cv), self.evaluations
        try:
            self.evaluate_all()
            return self.outputs.copy(), self.fitness.copy()
        finally:
            self.outputs[...] = saved[0]
            self.fitness[...] = saved[1]
            self._cv = saved[2]
            self.evaluations = saved[3]

    # ---------------------------------------------------------------- variation
    def _stage(self, node: int, slot: int, operand: int) -> "_Staged":
        """Change the operand and evaluate ``node`` and its dependents into the staging buffer.

        The caches (``outputs``, ``fitness``, constant values) are untouched: :meth:`_commit` copies
        the staged results in, :meth:`_discard` restores the operand. Cheap paths, none of which
        changes a result: a constant-valued node (head, or tail node over constants only) is computed
        as a scalar and, if its value did not change, does not propagate; constant values reach row
        kernels as scalars (broadcast); the fitness of a constant node comes from the fitness's
        ``constant_fitness`` hook, or is looked up by value when that constant has been seen before.
        """
        if not 0 <= slot < self._ar[node]:
            raise ValueError(f"node {node} has no operand slot {slot}")
        if not self.is_valid_operand(node, operand):
            raise ValueError(f"node {operand} is not a valid operand of {self.region(node)} node {node}")
        old = self._a0[node] if slot == 0 else self._a1[node]
        self._set_operand(node, slot, old, operand)
        out, S = self.outputs, self._stage_buf
        op, a0, a1, cv = self._op, self._a0, self._a1, self._cv
        hk, tk = self._hk, self._tk
        memo = self._const_fit
        cfit = self._cfit
        ts, L = self.tail_start, self.size
        missing = _MISSING
        mark = bytearray(L)
        pos: dict[int, int] = {}
        newv: dict[int, float | None] = {}
        dirty: list[int] = []
        cidx: list[int] = []
        cvals: list[float] = []
        ridx: list[int] = []
        k = 0
        with np.errstate(all="ignore"):
            for j in range(node, L):
                p, q = a0[j], a1[j]
                if j != node and not (mark[p] or mark[q]):
                    continue
                A = newv.get(p, missing)
                if A is missing:
                    A = cv[p]
                B = newv.get(q, missing)
                if B is missing:
                    B = cv[q]
                if A is not None and B is not None:
                    v = hk[op[j]](A, B)
                    if j < ts:
                        v = HEAD_LIMIT if v > HEAD_LIMIT else (-HEAD_LIMIT if v < -HEAD_LIMIT else v)
                    if v == cv[j] and j != node:
                        continue  # unchanged constant: dependents need no re-evaluation
                    newv[j] = v
                    cidx.append(len(dirty))
                    cvals.append(v)
                else:
                    if A is None:
                        r = pos.get(p)
                        A = out[p] if r is None else S[r]
                    if B is None:
                        r = pos.get(q)
                        B = out[q] if r is None else S[r]
                    tk[op[j]](S[k], A, B)
                    newv[j] = None
                    pos[j] = k
                    ridx.append(len(dirty))
                    k += 1
                mark[j] = 1
                dirty.append(j)
            nrow = k
            self.evaluations += len(dirty)
            dfit = np.empty(len(dirty))
            cfv = None
            miss: list[tuple[int, int, float]] = []
            if cvals:
                if cfit is not None:
                    cfv = self._constant_fitness(np.array(cvals))
                else:
                    cfv = np.empty(len(cvals))
                    for t, v in enumerate(cvals):
                        fv = memo.get(v) if v - v == 0.0 else math.inf  # v - v != 0 for inf/nan
                        if fv is None:
                            S[k].fill(v)
                            miss.append((t, k, v))
                            k += 1
                        else:
                            cfv[t] = fv
            if k:
                fit = self._fitness_of(S[:k])
                for t, r, v in miss:
                    cfv[t] = fit[r]
                    if len(memo) < _MEMO_MAX:
                        memo[v] = float(fit[r])
                if nrow:
                    dfit[ridx] = fit[:nrow]
            if cvals:
                dfit[cidx] = cfv
        return _Staged(node, slot, old, operand, dirty, dfit, newv, [dirty[i] for i in ridx])

    def _commit(self, st: "_Staged", save: bool) -> "Change | None":
        dirty = st.dirty
        out = self.outputs
        cv = self._cv
        change = None
        if save:
            change = Change(
                st.node, st.slot, st.old, st.new, dirty, out[dirty], self.fitness[dirty],
                {j: cv[j] for j in st.newv},
            )
        for j, v in st.newv.items():
            cv[j] = v
            if v is not None:
                out[j].fill(v)
        rows = st.rows
        if rows:
            n = len(rows)
            if n == rows[-1] - rows[0] + 1:
                out[rows[0] : rows[-1] + 1] = self._stage_buf[:n]
            else:
                out[rows] = self._stage_buf[:n]
        self.fitness[dirty] = st.fitness
        return change

    def _discard(self, st: "_Staged") -> None:
        self._set_operand(st.node, st.slot, st.new, st.old)

    def smut(self, node: int, slot: int, operand: int) -> Change:
        """Replace operand ``slot`` of ``node`` by ``operand``; re-evaluate ``node`` and its dependents
        (and only their fitness, in one batched call). Returns the record for :meth:`undo`."""
        return self._commit(self._stage(node, slot, operand), save=True)

    def _set_operand(self, node, slot, old, new):
        self._users[old].remove(node)
        self._users[new].append(node)
        if slot == 0:
            self._a0[node] = new
            if self._ar[node] == 1:
                self._a1[node] = new
        else:
            self._a1[node] = new

    def undo(self, change: Change) -> None:
        """Restore the population exactly as it was before ``change``."""
        if change.structure is not None:
            op, a0, a1, ar = change.structure
            self._op, self._a0, self._a1, self._ar = list(op), list(a0), list(a1), list(ar)
            self._rebuild_users()
        else:
            self._set_operand(change.node, change.slot, change.new, change.old)
        self.outputs[change.dirty] = change.rows
        self.fitness[change.dirty] = change.fitness
        for j, v in change.hval.items():
            self._cv[j] = v

    def _rebuild_users(self) -> None:
        users: list[list[int]] = [[] for _ in range(self.size)]
        for j in range(self.head_start, self.size):
            for a in self.operands(j):
                users[a].append(j)
        self._users = users

    def select_node(self, rng: np.random.Generator) -> int:
        """Depthwise selection (Kubalík & Babuška 2015); returns a function node."""
        hs, L = self.head_start, self.size
        n = hs + int(rng.integers(L - hs))
        deps = self.dependents(n)
        root = deps[int(np.argmin(self.fitness[deps]))] if len(deps) > 1 else n
        # depths (longest path from root) of the function nodes of root's expression
        depth = [-1] * (root + 1)
        depth[root] = 0
        a0, a1, ar = self._a0, self._a1, self._ar
        cand = []
        for j in range(root, hs - 1, -1):
            d = depth[j]
            if d >= 0:
                cand.append(j)
                d += 1
                if depth[a0[j]] < d:
                    depth[a0[j]] = d
                if ar[j] == 2 and depth[a1[j]] < d:
                    depth[a1[j]] = d
        k = len(cand)
        if k == 1:
            return root
        p = cand[int(rng.integers(k))]
        q = cand[int(rng.integers(k))]
        return q if depth[q] > depth[p] else p

    def random_operand(self, m: int, rng: np.random.Generator, old: int | None = None) -> int:
        """A random valid operand of node ``m`` (different from ``old`` when another exists).

        Head: uniform over constants and lower head nodes. Tail: first a category, uniformly among
        the non-empty ones of {variables, constant-valued (constant terminals + head), lower tail},
        then uniformly within it — uniform over all lower nodes would almost never pick a variable.
        """
        if m < self.tail_start:
            n = self.valid_operand_count(m)
            if old is None:
                return self.valid_operand(m, int(rng.integers(n)))
            if n == 1:
                return old
            return self._other_operand(m, int(rng.integers(n - 1)), old)
        nc, hs, ts = self.n_constants, self.head_start, self.tail_start
        n_cv = nc + (ts - hs)
        n_t = m - ts
        cats = []
        if hs > nc:
            cats.append(0)
        if n_cv:
            cats.append(1)
        if n_t:
            cats.append(2)
        if old is not None and m <= 1:
            return old
        for _ in range(32):
            c = cats[int(rng.integers(len(cats)))]
            if c == 0:
                a = nc + int(rng.integers(hs - nc))
            elif c == 1:
                r = int(rng.integers(n_cv))
                a = r if r < nc else hs + (r - nc)
            else:
                a = ts + int(rng.integers(n_t))
            if a != old:
                return a
        return a

    def propose(self, rng: np.random.Generator, selection: str = "depthwise") -> tuple[int, int, int]:
        """Node selection + a random operand slot and a new operand: ``(node, slot, operand)``.

        ``selection="depthwise"`` (SPEC §5) or ``"uniform"`` (any function node, Jackson's SNGP)."""
        if selection == "uniform":
            m = self.head_start + int(rng.integers(self.size - self.head_start))
        else:
            m = self.select_node(rng)
        ar = self._ar[m]
        slot = int(rng.integers(ar)) if ar > 1 else 0
        old = self._a0[m] if slot == 0 else self._a1[m]
        return m, slot, self.random_operand(m, rng, old)

    def random_smut(self, rng: np.random.Generator, selection: str = "depthwise") -> Change:
        """:meth:`propose` + :meth:`smut`."""
        return self.smut(*self.propose(rng, selection))

    def hill_climb_step(self, rng: np.random.Generator, best: float, selection: str = "depthwise") -> float:
        """One single-mutation iteration without undo records: stage, accept iff the population's best
        does not get worse, commit or discard. Returns the (new) best fitness."""
        st = self._stage(*self.propose(rng, selection))
        f = self.fitness.copy()
        f[st.dirty] = st.fitness
        nb = f.min()
        if nb <= best:
            self._commit(st, save=False)
            return nb
        self._discard(st)
        return best

    def _other_operand(self, m: int, k: int, old: int) -> int:
        """The k-th valid operand of ``m`` in the valid set with ``old`` removed."""
        if m < self.tail_start and old >= self.n_constants:
            ko = self.n_constants + (old - self.head_start)
        else:
            ko = old
        return self.valid_operand(m, k if k < ko else k + 1)

    def move_best(self, side: str) -> Change | None:
        """Overwrite the start ("left") or end ("right") of head and tail with a compact copy of the best
        expression; re-evaluate what changed. Returns an undo record (None if the best is a terminal)."""
        root = self.best_index
        if root < self.head_start:
            return None
        nodes = [j for j in self.nodes_of(root) if j >= self.head_start]
        H = [j for j in nodes if j < self.tail_start]
        T = [j for j in nodes if j >= self.tail_start]
        if side == "left":
            pos = [self.head_start + k for k in range(len(H))] + [self.tail_start + k for k in range(len(T))]
        else:
            pos = [self.tail_start - len(H) + k for k in range(len(H))] + [self.size - len(T) + k for k in range(len(T))]
        new = {j: p for j, p in zip(H + T, pos)}
        if all(j == p for j, p in new.items()):
            return None
        snap = [(self._op[j], self._ar[j], self._a0[j], self._a1[j]) for j in H + T]
        structure = (list(self._op), list(self._a0), list(self._a1), list(self._ar))
        dirty = list(range(self.head_start, self.size))
        change = Change(
            -1, -1, -1, -1, dirty, self.outputs[dirty], self.fitness[dirty], dict(enumerate(self._cv)), structure
        )
        for (c, ar, a0, a1), p in zip(snap, pos):
            self._op[p] = c
            self._ar[p] = ar
            self._a0[p] = new.get(a0, a0)
            self._a1[p] = new.get(a1, a1)
        self._rebuild_users()
        self.evaluate_all()
        return change


# ----------------------------------------------------------------------------------------------------
# result and engine
# ----------------------------------------------------------------------------------------------------


@dataclass
class SNGPResult:
    """Outcome of :meth:`SNGP.run`."""

    best_expression: Expression
    best_fitness: float
    best_index: int
    #: best fitness after each iteration (length ``iterations``)
    history: np.ndarray
    iterations: int
    elapsed: float
    #: "iterations" | "time" | "target" | "callback"
    stopped_by: str
    #: the final population (inspection: outputs, fitness, operands, users, ``expression_of``)
    population: Population = field(repr=False)
    initial_best_fitness: float = float("inf")
    #: node evaluations (kernel calls) during the run, initial population included
    evaluations: int = 0
    #: restarts from a fresh population (``restart_after``); ``best_*`` may come from before one, in
    #: which case ``best_index`` is the best node of the final population, not of ``best_expression``
    restarts: int = 0

    def expression_of(self, i: int) -> Expression:
        return self.population.expression_of(i)


_ENGINE_KWARGS = (
    "population_size",
    "head_fraction",
    "head_functions",
    "tail_functions",
    "constants",
    "max_iterations",
    "time_limit",
    "target_fitness",
    "mutations_per_iteration",
    "move_best",
    "move_interval",
    "selection",
    "restart_after",
    "random_state",
    "callback",
    "progress",
)


def _check_functions(funcs, name: str) -> tuple[str, ...]:
    if isinstance(funcs, str):
        funcs = (funcs,)
    try:
        funcs = tuple(funcs)
    except TypeError:
        raise ValueError(f"{name} must be a sequence of function names; got {funcs!r}") from None
    for f in funcs:
        if not isinstance(f, str):
            raise ValueError(f"{name}: function names must be strings; got {f!r}")
        get_primitive(f)  # ValueError with did-you-mean
    if len(set(funcs)) != len(funcs):
        funcs = tuple(dict.fromkeys(funcs))
    return funcs


class SNGP:
    """The SNGP engine (see the module docstring for the method and the choices made).

    Keyword-only parameters: ``population_size`` (L, all nodes incl. terminals; default 200),
    ``head_fraction`` (share of the function nodes in the head, default 0.5), ``head_functions``,
    ``tail_functions``, ``constants``, ``max_iterations`` (5000), ``time_limit`` (seconds, 300),
    ``target_fitness`` (stop when best ≤ it), ``mutations_per_iteration`` (1), ``move_best``
    (None | "left" | "right"), ``move_interval`` (iterations between moves, 50), ``selection``
    ("depthwise" as in SPEC §5, or "uniform" over all function nodes), ``restart_after`` (None, or
    restart from a fresh random population after that many iterations without improvement; the best
    expression found before is kept), ``random_state``,
    ``callback(iteration, best_fitness)`` (1-based iteration; returning True stops), ``progress``
    (tqdm bar).
    """

    def __init__(self, **kwargs):
        check_kwargs(kwargs, _ENGINE_KWARGS, "SNGP")
        self.population_size = check_positive_int(kwargs.get("population_size", 200), "population_size", minimum=2)
        hf = kwargs.get("head_fraction", 0.5)
        if isinstance(hf, bool) or not isinstance(hf, (int, float)) or not 0.0 <= hf < 1.0:
            raise ValueError(f"head_fraction must be a number in [0, 1); got {hf!r}")
        self.head_fraction = float(hf)
        self.head_functions = _check_functions(kwargs.get("head_functions", HEAD_FUNCTIONS), "head_functions")
        self.tail_functions = _check_functions(kwargs.get("tail_functions", TAIL_FUNCTIONS), "tail_functions")
        if not self.tail_functions:
            raise ValueError("tail_functions is empty: the tail needs at least one function")
        consts = kwargs.get("constants", DEFAULT_CONSTANTS)
        consts = np.atleast_1d(np.asarray(consts if consts is not None else (), dtype=float))
        if consts.ndim != 1:
            raise ValueError(f"constants must be a 1-D sequence of numbers; got shape {consts.shape}")
        check_finite(consts, "constants")
        self.constants = tuple(float(c) for c in consts)
        self.max_iterations = check_positive_int(kwargs.get("max_iterations", 5000), "max_iterations", minimum=0)
        tl = kwargs.get("time_limit", 300.0)
        if tl is not None and (isinstance(tl, bool) or not isinstance(tl, (int, float)) or not tl > 0):
            raise ValueError(f"time_limit must be a positive number of seconds or None; got {tl!r}")
        self.time_limit = None if tl is None else float(tl)
        tf = kwargs.get("target_fitness", None)
        if tf is not None and (isinstance(tf, bool) or not isinstance(tf, (int, float)) or math.isnan(tf)):
            raise ValueError(f"target_fitness must be a number or None; got {tf!r}")
        self.target_fitness = None if tf is None else float(tf)
        self.mutations_per_iteration = check_positive_int(
            kwargs.get("mutations_per_iteration", 1), "mutations_per_iteration"
        )
        mb = kwargs.get("move_best", None)
        if mb not in (None, "left", "right"):
            raise ValueError(f"move_best must be None, 'left' or 'right'; got {mb!r}")
        self.move_best = mb
        self.move_interval = check_positive_int(kwargs.get("move_interval", 50), "move_interval")
        sel = kwargs.get("selection", "depthwise")
        if sel not in ("depthwise", "uniform"):
            raise ValueError(f"selection must be 'depthwise' or 'uniform'; got {sel!r}")
        self.selection = sel
        ra = kwargs.get("restart_after", None)
        self.restart_after = None if ra is None else check_positive_int(ra, "restart_after")
        self.random_state = kwargs.get("random_state", None)
        cb = kwargs.get("callback", None)
        if cb is not None and not callable(cb):
            raise ValueError(f"callback must be callable or None; got {cb!r}")
        self.callback = cb
        self.progress = bool(kwargs.get("progress", False))
        self.population: Population | None = None
        # head needs constants; checked here so a bad configuration fails before data arrive
        if self.head_fraction > 0 and not self.constants:
            raise ValueError("the head needs at least one constant: pass constants or head_fraction=0")
        if self.head_fraction > 0 and not self.head_functions:
            raise ValueError("head_functions is empty: pass functions or head_fraction=0")

    def __repr__(self) -> str:
        return (
            f"SNGP(population_size={self.population_size}, head_fraction={self.head_fraction}, "
            f"max_iterations={self.max_iterations}, time_limit={self.time_limit}, "
            f"random_state={self.random_state!r})"
        )

    # -------------------------------------------------------------------------------------------
    def sizes(self, n_variables: int) -> tuple[int, int, int]:
        """(n_terminals, n_head, n_tail) for ``n_variables`` inputs; ValueError if L is too small."""
        n_terms = len(self.constants) + n_variables
        n_func = self.population_size - n_terms
        if n_func < 1:
            raise ValueError(
                f"population_size={self.population_size} is too small for the {n_terms} terminals "
                f"({len(self.constants)} constants + {n_variables} variables): it counts every node, "
                f"so it must be at least {n_terms + 1}"
            )
        n_head = int(round(self.head_fraction * n_func))
        n_head = min(n_head, n_func - 1)
        return n_terms, n_head, n_func - n_head

    def initialize(self, X, fitness, variable_names=None, rng=None) -> Population:
        """Validate the inputs and build a random, fully evaluated population."""
        X = np.asarray(X, dtype=float)
        if X.ndim == 1:
            raise ValueError(f"X must be 2-D (n_samples, n_variables); got shape {X.shape} — use X[:, None]")
        if X.ndim != 2 or X.shape[0] < 1 or X.shape[1] < 1:
            raise ValueError(f"X must have shape (n_samples >= 1, n_variables >= 1); got {X.shape}")
        check_finite(X, "X")
        if not callable(fitness):
            raise ValueError(f"fitness must be callable (outputs (k, n) -> (k,)); got {fitness!r}")
        nv = X.shape[1]
        if variable_names is None:
            variable_names = tuple(f"x{k}" for k in range(nv))
        else:
            variable_names = tuple(str(v) for v in variable_names)
            if len(variable_names) != nv:
                raise ValueError(f"variable_names has {len(variable_names)} names for {nv} variables")
            if len(set(variable_names)) != nv:
                raise ValueError(f"variable_names must be distinct; got {variable_names}")
        _, n_head, n_tail = self.sizes(nv)
        if rng is None:
            rng = np.random.default_rng(self.random_state)
        pop = Population(
            np.ascontiguousarray(X),
            fitness,
            constants=self.constants,
            variables=variable_names,
            n_head=n_head,
            n_tail=n_tail,
            head_functions=self.head_functions,
            tail_functions=self.tail_functions,
        )
        pop.randomize(rng)
        pop.evaluate_all()
        self.population = pop
        return pop

    def expression_of(self, i: int) -> Expression:
        """Expression of node ``i`` of the population of the last :meth:`run`."""
        if self.population is None:
            raise ValueError("no population yet: call run() first")
        return self.population.expression_of(i)

    def run(self, X, fitness, variable_names=None) -> SNGPResult:
        """Evolve on inputs ``X`` (n_samples, n_variables) under ``fitness`` (lower is better)."""
        t0 = time.perf_counter()
        rng = np.random.default_rng(self.random_state)
        pop = self.initialize(X, fitness, variable_names, rng)
        best = pop.best_fitness
        initial = best
        max_it = self.max_iterations
        history = np.empty(max_it)
        deadline = math.inf if self.time_limit is None else t0 + self.time_limit
        target = -math.inf if self.target_fitness is None else self.target_fitness
        k_mut = self.mutations_per_iteration
        cb = self.callback
        move = self.move_best
        move_every = self.move_interval
        sel = self.selection
        restart_after = self.restart_after
        last_gain = 0  # iteration of the current population's last improvement
        current_best = best
        archive: tuple[float, Expression] | None = None  # best of the populations before a restart
        restarts = 0
        bar = None
        if self.progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=max_it, desc="SNGP", unit="it")
        it = 0
        stopped = "iterations"
        perf = time.perf_counter
        try:
            if best <= target:
                stopped = "target"
            else:
                while it < max_it:
                    if perf() >= deadline:
                        stopped = "time"
                        break
                    if k_mut == 1:
                        best = pop.hill_climb_step(rng, best, sel)
                    else:
                        changes = [pop.random_smut(rng, sel) for _ in range(k_mut)]
                        nb = pop.fitness.min()
                        if nb <= best:
                            best = nb
                        else:
                            for ch in reversed(changes):
                                pop.undo(ch)
                    if move is not None and (it + 1) % move_every == 0:
                        ch = pop.move_best(move)
                        if ch is not None:
                            nb = pop.fitness.min()
                            if nb <= best:
                                best = nb
                            else:
                                pop.undo(ch)
                    if restart_after is not None:
                        if best < current_best:
                            current_best, last_gain = best, it
                        elif it - last_gain >= restart_after:
                            if archive is None or best < archive[0]:
                                archive = (best, pop.expression_of(pop.best_index))
                            pop.randomize(rng)
                            pop.evaluate_all()
                            best = current_best = pop.best_fitness
                            last_gain = it
                            restarts += 1
                    history[it] = best if archive is None else min(best, archive[0])
                    it += 1
                    if bar is not None:
                        bar.update(1)
                        if it % 50 == 0:
                            bar.set_postfix(best=f"{best:.4g}")
                    if cb is not None and cb(it, float(best)):
                        stopped = "callback"
                        break
                    if best <= target:
                        stopped = "target"
                        break
        finally:
            if bar is not None:
                bar.close()
        bi = pop.best_index
        best_expression, best_fitness = pop.expression_of(bi), float(pop.fitness[bi])
        if archive is not None and archive[0] < best_fitness:
            best_fitness, best_expression = float(archive[0]), archive[1]
        return SNGPResult(
            best_expression=best_expression,
            best_fitness=best_fitness,
            best_index=bi,
            history=history[:it].copy(),
            iterations=it,
            elapsed=time.perf_counter() - t0,
            stopped_by=stopped,
            population=pop,
            initial_best_fitness=float(initial),
            evaluations=pop.evaluations,
            restarts=restarts,
        )
