"""Sensitivities of a study's outputs to its keys, from the variants' results alone.

* **Standardized regression coefficients** (SRC, any design): the least-squares fit of
  y = b0 + Σ b_j x_j over the successful variants, with every x_j and y scaled to zero mean and
  unit standard deviation; SRC_j = b_j σ(x_j) / σ(y). |SRC_j| ranks the keys by how much of the
  output's spread in this design each one drives (for a linear response with independent
  inputs, Σ SRC_j² = R²). The unscaled b_j (the regression slope) and the elasticity
  b_j x̄_j / ȳ (% of output per % of key, at the design's mean) are given beside them.
* **Finite-difference slopes** (grids): along each key's axis of the grid, the difference
  quotients Δy / Δx between neighbouring levels with every other key held, averaged over all
  such pairs whose two variants succeeded. For a response linear in each key this is the slope
  exactly, with or without interactions between the keys (it is then the slope at the mean of
  the other keys' levels).

Pure NumPy on arrays: nothing here knows about pantographs.
"""

from __future__ import annotations

import math

import numpy as np


def regression(X: np.ndarray, y: np.ndarray) -> dict:
    """SRC, slopes and elasticities of y (n,) on the columns of X (n, k).

    Rows with a non-finite y are left out; a key that does not vary among the rows left (one
    grid level) gets NaN, as do all keys when fewer rows than keys + 2 remain or y is constant.
    Returns ``{"src": (k,), "slope": (k,), "elasticity": (k,), "r2": float, "n": int}``.
    """
    X = np.asarray(X, dtype=float)
    y = np.asarray(y, dtype=float)
    k = X.shape[1]
    ok = np.isfinite(y) & np.isfinite(X).all(axis=1)
    X, y = X[ok], y[ok]
    nan = np.full(k, np.nan)
    out = {"src": nan.copy(), "slope": nan.copy(), "elasticity": nan.copy(), "r2": math.nan,
           "n": int(y.size)}
    if y.size < 3:  # at least keys + 2 rows; and no NumPy warning on an empty set
        return out
    sx, sy = X.std(axis=0), y.std()
    live = sx > 1e-14 * np.maximum(np.abs(X).max(axis=0, initial=0), 1e-300)
    if y.size < live.sum() + 2 or not sy > 0 or not live.any():
        return out
    Z = (X[:, live] - X[:, live].mean(axis=0)) / sx[live]
    zy = (y - y.mean()) / sy
    beta, *_ = np.linalg.lstsq(Z, zy, rcond=None)
    resid = zy - Z @ beta
    out["src"][live] = beta
    out["slope"][live] = beta * sy / sx[live]
    ybar = y.mean()
    if ybar != 0:
        out["elasticity"][live] = out["slope"][live] * X[:, live].mean(axis=0) / ybar
    out["r2"] = float(1 - resid @ resid / (zy @ zy))
    return out


def grid_slopes(levels: list[np.ndarray], Y: np.ndarray) -> np.ndarray:
    """Mean finite-difference slope of Y along each axis of the grid.

    ``levels[j]`` are key j's levels (length n_j) and ``Y`` has shape (n_1, ..., n_k) (the
    design's rows reshaped, the first key varying slowest), NaN where a variant failed. A key
    with a single level, or with no pair of neighbouring successful variants, gets NaN.
    """
    Y = np.asarray(Y, dtype=float)
    slopes = np.full(len(levels), np.nan)
    for j, x in enumerate(levels):
        x = np.asarray(x, dtype=float)
        if x.size < 2:
            continue
        shape = [1] * Y.ndim
        shape[j] = x.size - 1
        q = np.diff(Y, axis=j) / np.diff(x).reshape(shape)
        q = q[np.isfinite(q)]
        if q.size:
            slopes[j] = q.mean()
    return slopes


def grid_elasticities(levels: list[np.ndarray], Y: np.ndarray, slopes: np.ndarray
                      ) -> np.ndarray:
    """The slopes as % of output per % of key, at the grid's centre and the mean output."""
    ybar = np.nanmean(Y) if np.isfinite(Y).any() else math.nan
    centre = np.array([0.5 * (np.min(x) + np.max(x)) for x in levels])
    with np.errstate(divide="ignore", invalid="ignore"):
        return slopes * centre / ybar if ybar else np.full(len(levels), np.nan)
