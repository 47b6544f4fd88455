"""`ValueFunction`: V̂(x) = θᵀφ(x) on an equidistant grid, the Bellman right-hand side
RHS(x, u) = r(x, u, f(x, u)) + γ V̂(f(x, u)) that Baseline maximises and the proxy's training set
ranks, a CasADi export and a versioned NPZ file. The value layer imports only the plant layer.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._checks import as_batch
from ..plants.plant import Plant
from .basis import Grid, make_grid

__all__ = ["ValueFunction", "FORMAT", "FORMAT_VERSION"]

FORMAT = "casadi_sngp.value_function"
FORMAT_VERSION = 1


@dataclass(eq=False)
class ValueFunction:
    theta: np.ndarray
    grid: Grid
    plant_name: str
    gamma: float
    epsilon: float
    iterations: int
    converged: bool
    #: ‖θ − θ⁻‖∞ after every sweep (plain) or Bellman residual after every policy step (accelerated)
    residuals: np.ndarray
    method: str = "plain"
    #: the plant's physical parameters and anything else worth keeping with the file
    metadata: dict[str, Any] = field(default_factory=dict)

    def __call__(self, X) -> np.ndarray:
        """V̂ at a batch of states (n, n_x) → (n,). States outside the grid are wrapped/clipped first."""
        return self.grid.basis(as_batch(X, self.grid.n_dims, "X")) @ self.theta

    def check_plant(self, plant: Plant) -> None:
        """Refuse a plant whose state dimension differs from the grid's."""
        if self.grid.n_dims != plant.n_states:
            raise ValueError(
                f"value function has {self.grid.n_dims} state dimensions, plant {plant.name!r} has {plant.n_states}"
            )

    def rhs(self, plant: Plant, X, actions, next_states=None) -> np.ndarray:
        """RHS(x, u) = r(x, u, f(x, u)) + γ V̂(f(x, u)) for every state of X (n, n_x) and every candidate
        action (M, n_u), shape (n, M). ``next_states`` (n, M, n_x), as from ``plant.step_all``, saves the
        transitions when already at hand."""
        self.check_plant(plant)
        X = plant.check_states(X)
        actions = plant.check_actions(actions, "actions")
        if next_states is not None:
            next_states = plant.check_next_states(next_states, X.shape[0], actions.shape[0])
        return self.rhs_unchecked(plant, X, actions, next_states)

    def rhs_unchecked(self, plant: Plant, X: np.ndarray, actions: np.ndarray, next_states=None) -> np.ndarray:
        """:meth:`rhs` without input validation, for inner loops that already hold valid arrays."""
        Xn = plant.step_all_unchecked(X, actions) if next_states is None else next_states
        n, M = Xn.shape[:2]
        return plant.reward_all_unchecked(X, actions, Xn) + self.gamma * self(Xn.reshape(n * M, -1)).reshape(n, M)

    @property
    def theta_grid(self) -> np.ndarray:
        """θ reshaped to the grid, shape ``grid.counts``."""
        return self.theta.reshape(self.grid.counts)

    def to_casadi(self, name: str = "V"):
        """A ``casadi.Function`` x ↦ θᵀφ(x) (MX, linear interpolant) that wraps/clips like ``__call__``."""
        import casadi as ca

        interp = ca.interpolant(
            f"{name}_table", "linear", [list(a) for a in self.grid.axes], self.theta_grid.ravel(order="F").tolist()
        )
        x = ca.MX.sym("x", self.grid.n_dims)
        comps = []
        for j in range(self.grid.n_dims):
            lo, hi = float(self.grid.lower[j]), float(self.grid.upper[j])
            xj = x[j]
            if self.grid.wrap[j]:
                xj = xj - (hi - lo) * ca.floor((xj - lo) / (hi - lo))
            comps.append(ca.fmin(ca.fmax(xj, lo), hi))
        return ca.Function(name, [x], [interp(ca.vertcat(*comps))], ["x"], ["V"])

    # ------------------------------------------------------------------ files
    def save(self, path) -> Path:
        path = Path(path)
        meta = {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "plant": self.plant_name,
            "gamma": self.gamma,
            "epsilon": self.epsilon,
            "iterations": self.iterations,
            "converged": self.converged,
            "method": self.method,
            "grid": {
                "lower": self.grid.lower.tolist(),
                "upper": self.grid.upper.tolist(),
                "counts": list(self.grid.counts),
                "wrap": list(self.grid.wrap),
            },
            "metadata": self.metadata,
        }
        with open(path, "wb") as fh:
            np.savez_compressed(fh, theta=self.theta, residuals=self.residuals, meta=np.array(json.dumps(meta)))
        return path

    @classmethod
    def load(cls, path) -> "ValueFunction":
        if not Path(path).is_file():
            raise ValueError(f"{path}: no such value-function file")
        try:
            with np.load(Path(path), allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
                theta = np.asarray(data["theta"], dtype=float)
                residuals = np.asarray(data["residuals"], dtype=float)
        except (KeyError, ValueError, OSError) as exc:
            raise ValueError(f"{path}: not a casadi_sngp value-function file ({exc})") from exc
        if meta.get("format") != FORMAT:
            raise ValueError(f"{path}: format is {meta.get('format')!r}, expected {FORMAT!r}")
        if meta.get("version") != FORMAT_VERSION:
            raise ValueError(f"{path}: unsupported version {meta.get('version')!r} (this is version {FORMAT_VERSION})")
        try:
            g = meta["grid"]
            grid = make_grid(g["lower"], g["upper"], g["counts"], g["wrap"])
            if theta.shape != (grid.n_points,):
                raise ValueError(f"theta has shape {theta.shape}, grid has {grid.n_points} points")
            return cls(
                theta=theta,
                grid=grid,
                plant_name=str(meta["plant"]),
                gamma=float(meta["gamma"]),
                epsilon=float(meta["epsilon"]),
                iterations=int(meta["iterations"]),
                converged=bool(meta["converged"]),
                residuals=residuals,
                method=str(meta["method"]),
                metadata=dict(meta.get("metadata", {})),
            )
        except KeyError as exc:
            raise ValueError(f"{path}: missing field {exc}") from exc

    def __repr__(self) -> str:
        return (
            f"ValueFunction({self.plant_name!r}, grid={self.grid.counts}, gamma={self.gamma}, "
            f"method={self.method!r}, iterations={self.iterations}, converged={self.converged})"
        )
