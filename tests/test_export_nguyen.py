"""Smoke test of the Nguyen bench harness (bench/nguyen.py) with a tiny budget.

The SNGP half runs against a stand-in regressor (least squares on sqrt(x)) so the harness is tested
independently of the engine; the gplearn half runs only if gplearn (a bench-only dependency) is installed.
"""

from __future__ import annotations

import importlib.util
import pathlib

import numpy as np
import pytest

_PATH = pathlib.Path(__file__).resolve().parents[1] / "bench" / "nguyen.py"


def _load():
    spec = importlib.util.spec_from_file_location("bench_nguyen", _PATH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


class StandIn:
    """Fits y ≈ a + b·sqrt(|x|) by least squares; accepts the SNGPRegressor keywords the bench passes."""

    def __init__(self, *, time_limit, random_state, **settings):
        self.settings = settings

    def fit(self, X, y):
        A = np.column_stack([np.ones(len(X)), np.sqrt(np.abs(X[:, 0]))])
        self.coef_ = np.linalg.lstsq(A, y, rcond=None)[0]
        return self

    def predict(self, X):
        return self.coef_[0] + self.coef_[1] * np.sqrt(np.abs(X[:, 0]))


def test_nguyen_definitions_and_data():
    mod = _load()
    assert list(mod.NGUYEN) == [f"Nguyen-{k}" for k in range(1, 9)]
    Xtr, ytr, Xte, yte = mod.make_data("Nguyen-7", 3)
    assert Xtr.shape == (20, 1) and Xte.shape == (100, 1)
    assert Xtr.min() >= 0 and Xtr.max() <= 2
    np.testing.assert_allclose(ytr, np.log(Xtr[:, 0] + 1) + np.log(Xtr[:, 0] ** 2 + 1))
    assert not np.array_equal(mod.make_data("Nguyen-7", 4)[0], Xtr)  # seeds differ
    np.testing.assert_array_equal(mod.make_data("Nguyen-7", 3)[0], Xtr)  # and are reproducible
    x = np.array([0.5])
    assert mod.NGUYEN["Nguyen-4"][0](x)[0] == pytest.approx(sum(0.5**k for k in range(1, 7)))
    assert mod.NGUYEN["Nguyen-5"][0](x)[0] == pytest.approx(np.sin(0.25) * np.cos(0.5) - 1)
    assert mod.r2_score([1.0, 2.0, 3.0], [1.0, 2.0, 3.0]) == 1.0
    assert mod.r2_score([1.0, 2.0], [np.nan, 1.0]) == -np.inf


@pytest.mark.slow
def test_harness_with_stand_in():
    pytest.importorskip("gplearn")
    mod = _load()
    res = mod.run_nguyen_comparison(0.3, [0, 1], problems=["Nguyen-8"], sngp_factory=StandIn)
    s, g = res["problems"]["Nguyen-8"]["sngp"], res["problems"]["Nguyen-8"]["gplearn"]
    assert s["success_rate"] == 1.0 and s["median_r2"] == pytest.approx(1.0)
    assert len(g["runs"]) == 2 and all(r["seconds"] < 5.0 for r in g["runs"])
    assert 0.0 <= g["success_rate"] <= 1.0
    assert "Nguyen-8" in mod.format_table(res)
    with pytest.raises(ValueError, match="unknown problem"):
        mod.run_nguyen_comparison(0.3, [0], problems=["Nguyen-9"])
    with pytest.raises(ValueError, match="budget"):
        mod.run_nguyen_comparison(0.0, [0])
