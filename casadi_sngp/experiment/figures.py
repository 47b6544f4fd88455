"""Figures of the reproduction (paper Figs. 1, 5, 6, 7). Each function returns a matplotlib Figure."""

from __future__ import annotations

import functools
import io

import numpy as np

__all__ = ["plot_pr", "plot_coverage", "plot_value_trajectory", "plot_time_response"]

_COLORS = {"Baseline": "0.3", "Raw": "tab:orange", "RawGrid": "tab:brown", "Hybrid": "tab:blue", "HybridGrid": "tab:green",
           "optimal control (ceiling)": "tab:purple"}


@functools.cache
def _shown_figure_class():
    # matplotlib loads on first use only; one subclass for every figure
    from matplotlib.figure import Figure

    class ShownFigure(Figure):
        """A Figure that Jupyter shows as PNG whatever the matplotlib backend (no pyplot needed)."""

        def _repr_png_(self) -> bytes:
            buf = io.BytesIO()
            self.savefig(buf, format="png")
            return buf.getvalue()

    return ShownFigure


def _figure(*args, **kwargs):
    # the object-oriented API: no pyplot state, safe in scripts, tests and notebooks alike
    return _shown_figure_class()(*args, **kwargs)


def plot_pr(pr_by_method: dict[str, np.ndarray], title: str = ""):
    """P_r of every simulation for each method (paper Fig. 5); 100 % = as good as the Baseline."""
    fig = _figure(figsize=(8, 3.6), layout="constrained")
    ax = fig.add_subplot()
    for name, pr in pr_by_method.items():
        pr = 100 * np.asarray(pr)
        ax.plot(np.arange(1, len(pr) + 1), pr, "o-", ms=3.5, lw=0.8, color=_COLORS.get(name),
                label=f"{name} (mean {pr.mean():.1f} %)")
    ax.axhline(100, color="k", lw=0.8, ls="--")
    ax.set_xlabel("simulation")
    ax.set_ylabel("$P_r$ [%]")
    ax.set_yscale("log")
    ax.set_title(title)
    ax.legend(fontsize=8)
    return fig


def plot_coverage(plant, states: np.ndarray, fitted: np.ndarray, title: str = ""):
    """Training states the proxy fits (its best action = RHS's) and those it does not (paper Fig. 6)."""
    fig = _figure(figsize=(5, 4.2), layout="constrained")
    ax = fig.add_subplot()
    ax.scatter(states[fitted, 0], states[fitted, 1], s=10, marker="o", c="tab:green", label=f"fitted ({fitted.mean():.1%})")
    ax.scatter(states[~fitted, 0], states[~fitted, 1], s=22, marker="x", c="tab:red", label="not fitted")
    ax.plot(*plant.goal, "k*", ms=12, label="goal")
    ax.set_xlabel(plant.state_names[0])
    ax.set_ylabel(plant.state_names[1])
    ax.set_title(title or "proxy coverage of the training states")
    ax.legend(fontsize=8, loc="upper right")
    return fig


def _break_at_wraps(plant, xs: np.ndarray) -> np.ndarray:
    """The path with a NaN row wherever a wrapped state jumps across its domain (no line drawn there)."""
    wrap = np.array([b == "wrap" for b in plant.boundary[: xs.shape[1]]])
    jumps = np.any(wrap & (np.abs(np.diff(xs, axis=0)) > plant.span[: xs.shape[1]] / 2), axis=1)
    return np.insert(xs, np.flatnonzero(jumps) + 1, np.nan, axis=0)


def plot_value_trajectory(plant, value_function, trajectory_states: np.ndarray, zoom: float = 0.08):
    """A closed-loop trajectory on the V̂ surface (left) and near the goal (right), paper Fig. 1."""
    fig = _figure(figsize=(10, 4.2), layout="constrained")
    axes = fig.subplots(1, 2)
    g = value_function.grid
    a0 = np.linspace(g.lower[0], g.upper[0], 161)
    a1 = np.linspace(g.lower[1], g.upper[1], 161)
    A0, A1 = np.meshgrid(a0, a1, indexing="ij")
    V = value_function(np.column_stack([A0.ravel(), A1.ravel()])).reshape(A0.shape)
    for k, ax in enumerate(axes):
        cs = ax.contourf(A0, A1, V, levels=30, cmap="viridis")
        xs = trajectory_states
        ax.plot(*_break_at_wraps(plant, xs[:, :2]).T, ".-", color="w", ms=2.5, lw=0.7)
        ax.plot(xs[0, 0], xs[0, 1], "o", color="tab:red", ms=6, label="start")
        ax.plot(*plant.goal, "k*", ms=10, label="goal")
        ax.set_xlabel(plant.state_names[0])
        ax.set_ylabel(plant.state_names[1])
        if k == 1:
            span = plant.span * zoom
            ax.set_xlim(plant.goal[0] - span[0], plant.goal[0] + span[0])
            ax.set_ylim(plant.goal[1] - span[1], plant.goal[1] + span[1])
            ax.set_title("near the goal")
        else:
            ax.set_title("Baseline trajectory on $\\hat V$")
            ax.legend(fontsize=8)
    fig.colorbar(cs, ax=axes, label="$\\hat V$")
    return fig


def plot_time_response(plant, trajectories: dict, state_index: int = 0, reference: float | None = None):
    """A state and the inputs over time for several policies (paper Fig. 7)."""
    n_u = plant.n_actions
    fig = _figure(figsize=(8, 2.4 * (1 + n_u)), layout="constrained")
    axes = fig.subplots(1 + n_u, 1, sharex=True)
    for name, traj in trajectories.items():
        t = traj.time
        # the legend carries the input chattering (Σ|Δu| per second, summed over the action dimensions)
        tv = float(np.sum(traj.input_total_variation[0]))
        axes[0].plot(t, traj.states[0, :, state_index], color=_COLORS.get(name), label=f"{name} (input TV {tv:.3g}/s)")
        for j in range(n_u):
            axes[1 + j].step(t[:-1], traj.actions[0, :, j], where="post", color=_COLORS.get(name), lw=0.9)
    if reference is not None:
        axes[0].axhline(reference, color="k", ls="--", lw=0.8, label="reference")
    axes[0].set_ylabel(plant.state_names[state_index])
    axes[0].legend(fontsize=8)
    for j in range(n_u):
        axes[1 + j].set_ylabel(plant.action_names[j])
    axes[-1].set_xlabel("time [s]")
    return fig
