"""Figures of the design report (PNG, labelled, with units). Host-side matplotlib, Agg backend.

Each function takes plain numpy arrays and a path, draws one figure and returns the path, so the
report, the notebooks and users can call them on any result.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

OBJECTIVE_LABELS = (
    "t_s(θ) [s]",
    "overshoot(θ) [%]",
    "|e_ss(θ)| [rad]",
    "max t_s(u,w,q) [s]",
    "max |δT| [N]",
)
_COLORS = plt.rcParams["axes.prop_cycle"].by_key()["color"]


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _wide_floor(vals: np.ndarray) -> float | None:
    """The smallest positive value of finite ``vals`` that are ≥ 0 and span more than 300 ×
    (the figures draw such an objective on a log scale); None otherwise."""
    pos = vals[vals > 0]
    if pos.size and vals.min() >= 0 and pos.max() / pos.min() > 300:
        return float(pos.min())
    return None


def plot_front(
    F: np.ndarray,
    path: str | Path,
    marks: Mapping[str, np.ndarray] | None = None,
    highlight: Mapping[str, np.ndarray] | None = None,
    labels: Sequence[str] = OBJECTIVE_LABELS,
) -> Path:
    """Scatter matrix of a Pareto front ``F [n, k]``; ``marks`` (e.g. the paper's K1..K5) as
    labelled crosses, ``highlight`` (e.g. the reduced candidates) as filled circles.

    Objectives spanning more than two decades are drawn on a log axis (symlog for zeros).
    """
    F = np.asarray(F, float)
    k = F.shape[1]
    allF = [F] + [np.atleast_2d(v) for v in (marks or {}).values()]
    allF += [np.atleast_2d(v) for v in (highlight or {}).values()]
    stack = np.concatenate([a[np.all(np.isfinite(a), axis=1)] for a in allF], axis=0)
    # per objective: the symlog threshold where it spans more than 300 × (None: linear)
    lin = [_wide_floor(stack[:, col]) for col in range(k)]
    lin = [None if t is None else max(t, 1e-6) for t in lin]
    fig, axes = plt.subplots(k, k, figsize=(2.4 * k, 2.4 * k))
    for i in range(k):
        for j in range(k):
            ax = axes[i, j]
            if i == j:
                v = F[:, i][np.isfinite(F[:, i])]
                bins = 15
                if lin[i] is not None and v.size and v.max() > lin[i]:
                    # on a log axis, bins equal in log (15 linear bins drew one block)
                    bins = np.concatenate([[0.0], np.geomspace(lin[i], v.max(), 15)])
                ax.hist(v, bins=bins, color="0.6")
            else:
                ax.scatter(F[:, j], F[:, i], s=9, color="0.45", label="front")
                for n, (name, v) in enumerate((highlight or {}).items()):
                    v = np.atleast_2d(v)
                    ax.scatter(v[:, j], v[:, i], s=30, color=_COLORS[n % 10], label=name)
                for name, v in (marks or {}).items():
                    v = np.atleast_2d(v)
                    ax.scatter(v[:, j], v[:, i], s=40, marker="x", color="k")
                    if np.all(np.isfinite(v[0, [i, j]])):
                        ax.annotate(
                            name,
                            (v[0, j], v[0, i]),
                            fontsize=7,
                            xytext=(2, 2),
                            textcoords="offset points",
                        )
            for axis, col in ((ax.xaxis, j), (ax.yaxis, i)):
                if i == j and axis is ax.yaxis:
                    continue
                if lin[col] is not None:
                    (ax.set_xscale if axis is ax.xaxis else ax.set_yscale)(
                        "symlog", linthresh=lin[col]
                    )
                    # at most about five decades labelled: eight decades of overshoot overlapped
                    axis.get_major_locator().numticks = 5
            if i == k - 1:
                ax.set_xlabel(labels[j], fontsize=8)
            if j == 0:
                ax.set_ylabel(labels[i], fontsize=8)
            ax.tick_params(labelsize=6)
    handles, lab = axes[0, 1].get_legend_handles_labels()
    if handles:
        fig.legend(handles, lab, loc="upper right", fontsize=8)
    fig.suptitle("Pareto front (merged over runs); × = paper's candidates evaluated here")
    return _save(fig, path)


def plot_parallel(
    F: np.ndarray,
    path: str | Path,
    highlight: Mapping[str, np.ndarray] | None = None,
    labels: Sequence[str] = OBJECTIVE_LABELS,
) -> Path:
    """Parallel-coordinates view of a front, each objective normalized to [0, 1].

    An objective ≥ 0 spanning more than 300 × (as in :func:`plot_front`) is normalized on
    ``log10(f + t)``, ``t`` its smallest positive value: linearly, a thrust peak of 6e5 N put
    every design below 6e4 N into the bottom tenth (its axis label says "log")."""
    F = np.asarray(F, float)
    labels = list(labels)
    allF = np.concatenate([F] + [np.atleast_2d(v) for v in (highlight or {}).values()])
    fin = np.where(np.isfinite(allF), allF, np.nan)
    shift = np.full(F.shape[1], np.nan)  # NaN: linear
    for c in range(F.shape[1]):
        t = _wide_floor(fin[:, c][np.isfinite(fin[:, c])])
        if t is not None:
            shift[c] = t
            labels[c] = f"{labels[c]} (log)"

    def scale(X):
        X = np.asarray(X, float)
        return np.where(np.isnan(shift), X, np.log10(np.maximum(X, 0.0) + np.nan_to_num(shift)))

    fin = scale(fin)
    lo, hi = np.nanmin(fin, axis=0), np.nanmax(fin, axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    fig, ax = plt.subplots(figsize=(8, 4))
    xs = np.arange(F.shape[1])
    # one collection for the whole front (a plot call per row took 3.6 s for 1 962 rows)
    segs = np.stack([np.broadcast_to(xs, F.shape), (scale(F) - lo) / span], axis=-1)
    ax.add_collection(LineCollection(list(segs), colors="0.7", linewidths=0.8))
    ax.set_xlim(xs[0] - 0.1, xs[-1] + 0.1)
    ax.set_ylim(-0.05, 1.05)
    for n, (name, v) in enumerate((highlight or {}).items()):
        for row in np.atleast_2d(v):
            ax.plot(xs, (scale(row) - lo) / span, color=_COLORS[n % 10], lw=2, label=name)
    ax.set_xticks(xs, labels, fontsize=8)
    ax.set_ylabel("normalized objective (0 = best on the front)")
    if highlight:
        ax.legend(fontsize=8)
    ax.set_title("Parallel coordinates of the Pareto front")
    return _save(fig, path)


def plot_time_series(
    t: np.ndarray,
    curves: Mapping[str, np.ndarray],
    path: str | Path,
    panels: Sequence[tuple[int, str]],
    title: str,
    reference: np.ndarray | None = None,
) -> Path:
    """One subplot per ``(column, ylabel)`` in ``panels``; ``curves[name]`` is ``[n_t, n_cols]``.

    A curve whose name starts with ``"_"`` is drawn thin and grey without a legend entry
    (Monte Carlo overlays).
    """
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.2 * len(panels)), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, (col, ylabel) in zip(axes, panels, strict=True):
        if reference is not None and col == panels[0][0]:
            ax.plot(t, reference, "k--", lw=1, label="reference")
        n = 0
        for name, y in curves.items():
            y = np.asarray(y)
            if name.startswith("_"):
                ax.plot(t, y[:, col], color="0.6", lw=0.5, alpha=0.5)
            else:
                ax.plot(t, y[:, col], color=_COLORS[n % 10], lw=1.3, label=name)
                n += 1
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="best")
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title(title)
    return _save(fig, path)


def plot_hv_history(history: np.ndarray, path: str | Path, front_hv: float | None = None) -> Path:
    """Hypervolume of each run's archive per generation, ``history [runs, generations]``.

    The engine's archive is a bounded subset of what the search evaluated (its truncation can
    lower its HV from one generation to the next); ``front_hv``, the HV of the front of every
    evaluated design that the report gives, is drawn beside it so the two are not confused."""
    history = np.atleast_2d(np.asarray(history, float))
    fig, ax = plt.subplots(figsize=(6, 3.5))
    gens = np.arange(1, history.shape[1] + 1)
    for r, h in enumerate(history):
        ax.plot(gens, h, marker="o", ms=3, label=f"run {r + 1}: engine archive")
    if front_hv is not None and np.isfinite(front_hv):
        ax.axhline(front_hv, color="k", ls="--", lw=1,
                   label=f"final front, every evaluated design: {front_hv:.4f}")  # fmt: skip
    ax.set_xlabel("generation")
    ax.set_ylabel("hypervolume (normalized objectives)")
    ax.set_title("Hypervolume per generation (engine archive, Monte Carlo)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    return _save(fig, path)


def plot_signal(t: np.ndarray, v: np.ndarray, path: str | Path, ylabel: str, title: str) -> Path:
    """A single signal (e.g. the wave disturbance of eq. 37)."""
    fig, ax = plt.subplots(figsize=(8, 2.8))
    ax.plot(t, v, lw=0.8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    return _save(fig, path)
