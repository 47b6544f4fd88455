"""Per-proxy checkpoints of a reproduce run, so an interrupted run loses at most the proxies in flight.

Every evolved proxy is written to ``<out>/checkpoints/proxy_<k>.json`` the moment its SNGP run ends
(atomically: a temporary file renamed into place). A later run with the same output directory and the
same evolution settings loads those files instead of evolving again; since a proxy is a pure function
of its seed and settings (unless the time limit stopped it), the resumed run gives the same results.

A checkpoint is used only if its ``key`` (benchmark, plant parameters, value-function and fitness
settings, SNGP settings, the proxy's seed; :func:`checkpoint_key`) matches and its stored coverage is what the proxy scores on
the current training set; anything else — another setting, a stale or damaged file — is evolved anew.

Schema (version 1)::

    {"format": "casadi_sngp.checkpoint.proxy", "version": 1, "key": {...}, "evolved": {...}}

with ``evolved`` as written by :meth:`casadi_sngp.proxy.evolve.EvolvedProxy.to_dict`.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import warnings
from pathlib import Path

import numpy as np

from ..proxy.evolve import EvolvedProxy
from ..proxy.fitness import fitted_flags

__all__ = ["CHECKPOINT_FORMAT", "CHECKPOINT_VERSION", "checkpoint_key", "checkpoint_path", "save_checkpoint", "load_checkpoint"]

CHECKPOINT_FORMAT = "casadi_sngp.checkpoint.proxy"
CHECKPOINT_VERSION = 1


def checkpoint_key(cfg, plant, proxy_seed: int) -> dict:
    """Everything proxy ``proxy_seed`` of a run configured by ``cfg`` depends on, as plain JSON: the
    plant, the value function's settings, the SNGP settings (:meth:`SNGPConfig.key`: a setting added
    later enters only when it differs from its default, so older checkpoints still match), what SNGP
    searches on and the fitness weights; the proxy kind and the input penalty only when they differ from
    their defaults (next-state, 0), so checkpoints written before those settings existed still match."""
    key = {"benchmark": cfg.benchmark, "plant_params": dict(plant.params), "proxy_seed": int(proxy_seed)}
    if not _is_builtin(plant):
        # a user's plant is known by its functions, not by a name and parameters it may not have
        key["plant_functions"] = plant_fingerprint(plant)
    key.update(cfg.sngp.key())
    key.update(features=cfg.features, weighting=cfg.weighting)
    if cfg.proxy != "next-state":
        key["proxy"] = cfg.proxy
    if cfg.input_penalty != 0.0:
        key["input_penalty"] = float(cfg.input_penalty)
    key["value_function"] = {k: plant.defaults.get(k) for k in ("gamma", "grid", "epsilon")}
    # round-trip through JSON so tuples and lists compare equal after loading
    return json.loads(json.dumps(key))


def _is_builtin(plant) -> bool:
    from ..plants import PLANTS

    if plant.name not in PLANTS:
        return False
    return plant_fingerprint(plant) == plant_fingerprint(PLANTS[plant.name](**dict(plant.params)))


def plant_fingerprint(plant) -> str:
    """SHA-256 of the plant's transition and reward functions (CasADi's serialisation) and its domain."""
    parts = [plant.raw_transition.serialize(), plant.reward_function.serialize(),
             repr((plant.boundary, plant.state_lower.tolist(), plant.state_upper.tolist(), plant.actions.tolist(), plant.ts))]
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()


def checkpoint_path(out: Path, index: int) -> Path:
    return Path(out) / "checkpoints" / f"proxy_{index:03d}.json"


def save_checkpoint(path: Path, key: dict, evolved: EvolvedProxy) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "key": key, "evolved": evolved.to_dict()}
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, 0o644)  # mkstemp makes it private; a checkpoint is a plain result file
        with os.fdopen(fd, "w") as fh:
            json.dump(data, fh)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def load_checkpoint(path: Path, key: dict, training_set) -> EvolvedProxy | None:
    """The checkpointed proxy at ``path`` if it belongs to ``key`` and still scores its stored coverage
    on ``training_set``; None if there is no such file, it belongs to other settings, or it is damaged
    (then with a warning)."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
        if data.get("format") != CHECKPOINT_FORMAT or data.get("version") != CHECKPOINT_VERSION:
            raise ValueError(f"not a version-{CHECKPOINT_VERSION} proxy checkpoint")
        if data.get("key") != key:
            return None
        evolved = EvolvedProxy.from_dict(data["evolved"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        warnings.warn(f"ignoring damaged checkpoint {path}: {exc}", RuntimeWarning, stacklevel=2)
        return None
    fitted = fitted_flags(training_set.proxy_scores(evolved.proxy), training_set.best)
    if fitted.shape != evolved.fitted.shape or not np.array_equal(fitted, evolved.fitted):
        warnings.warn(f"ignoring stale checkpoint {path}: its proxy no longer fits the training set as stored", RuntimeWarning, stacklevel=2)
        return None
    return evolved
