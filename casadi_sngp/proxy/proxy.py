"""`Proxy`: an evolved expression together with what its variables mean.

``inputs="next_state"`` (the paper's P(x')) reads the variables as the next state f(x, u) in physical
units; ``inputs="state_action"`` reads them as [x, u] (a Q-function-like P(x, u)). Policies only call
:meth:`Proxy.scores`, so they do not care which kind they hold. The next states come from the plant
(``Plant.step_all``); the proxy layer imports no policy code.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._checks import check_choice
from ..plants.plant import Plant
from ..sngp.expression import Expression

__all__ = ["Proxy", "PROXY_INPUTS", "PROXY_FORMAT", "PROXY_VERSION"]

PROXY_INPUTS = ("next_state", "state_action")
PROXY_FORMAT = "casadi_sngp.proxy"
PROXY_VERSION = 1


@dataclass(frozen=True, eq=False)
class Proxy:
    expression: Expression
    inputs: str = "next_state"
    #: provenance: seed, fitness, coverage, SNGP settings ...
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        check_choice(self.inputs, PROXY_INPUTS, "inputs")

    @property
    def _evaluate(self):
        fn = self.__dict__.get("_fn")
        if fn is None:
            from ..export.numpy import to_numpy

            fn = to_numpy(self.expression)
            object.__setattr__(self, "_fn", fn)
        return fn

    def __call__(self, Z) -> np.ndarray:
        """P at a batch of inputs Z, shape (n, n_variables) → (n,)."""
        Z = np.asarray(Z, dtype=float)
        if Z.ndim != 2 or Z.shape[1] != len(self.expression.variables):
            raise ValueError(f"proxy inputs must have shape (n, {len(self.expression.variables)}); got {Z.shape}")
        with np.errstate(all="ignore"):
            return np.asarray(self._evaluate(Z), dtype=float).reshape(Z.shape[0])

    def check_plant(self, plant: Plant) -> None:
        need = plant.n_states if self.inputs == "next_state" else plant.n_states + plant.n_actions
        if len(self.expression.variables) != need:
            raise ValueError(
                f"proxy has {len(self.expression.variables)} variables; plant {plant.name!r} with inputs "
                f"{self.inputs!r} needs {need}"
            )

    def scores(self, plant: Plant, X: np.ndarray, actions: np.ndarray, next_states=None) -> np.ndarray:
        """P for every state and candidate action, shape (n, M)."""
        n, M = X.shape[0], actions.shape[0]
        if self.inputs == "next_state":
            Xn = plant.step_all_unchecked(X, actions) if next_states is None else next_states
            Z = Xn.reshape(n * M, -1)
        else:
            Z = np.hstack([np.repeat(X, M, axis=0), np.tile(actions, (n, 1))])
        return self(Z).reshape(n, M)

    # --------------------------------------------------------------- files
    def to_dict(self) -> dict:
        from ..export.json import to_json

        return {
            "format": PROXY_FORMAT,
            "version": PROXY_VERSION,
            "inputs": self.inputs,
            "info": self.info,
            "expression": to_json(self.expression),
        }

    @classmethod
    def from_dict(cls, data: dict) -> "Proxy":
        from ..export.json import from_json

        if not isinstance(data, dict) or data.get("format") != PROXY_FORMAT:
            raise ValueError(f"not a casadi_sngp proxy (format {data.get('format') if isinstance(data, dict) else None!r})")
        if data.get("version") != PROXY_VERSION:
            raise ValueError(f"unsupported proxy version {data.get('version')!r} (this is version {PROXY_VERSION})")
        if "expression" not in data:
            raise ValueError("proxy file has no 'expression'")
        return cls(expression=from_json(data["expression"]), inputs=data.get("inputs", "next_state"), info=dict(data.get("info", {})))

    def save(self, path) -> Path:
        path = Path(path)
        path.write_text(json.dumps(self.to_dict(), indent=1))
        return path

    @classmethod
    def load(cls, path) -> "Proxy":
        try:
            data = json.loads(Path(path).read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not valid JSON ({exc})") from exc
        return cls.from_dict(data)
