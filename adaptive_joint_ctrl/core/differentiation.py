"""Smoothing differentiation of sampled signals by local polynomial least squares.

No rclpy here. For every sample ``t_i`` a polynomial of degree ``degree`` is fitted by
least squares to the ``2 * half_width + 1`` nearest samples (the window shifts inward at
the ends), and its value and first two derivatives at ``t_i`` are returned. On a uniform
grid this is exactly the Savitzky-Golay filter (``scipy.signal.savgol_filter`` with
``mode="interp"``); unlike that filter it also accepts non-uniform sample times, which a
bag recorded in real time has. A polynomial of degree ``<= degree`` is reproduced
exactly, with its derivatives.

Choosing the window: the fit's bias grows like ``h^(degree + 1 - m)`` for the m-th
derivative and its noise like ``sigma / h^(m + 1/2)`` (h the window half-length), so a
longer window trades bias for noise. The defaults of ``adaptive_joint_ctrl.bags.bag_reference``
(degree 3, 25 samples either side) are checked in test/test_bag_reference.py against the
cycloid sampled at 1 kHz with noise.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class SmoothedDerivatives(NamedTuple):
    """Value, first and second derivative at each sample, each shape (N,)."""

    value: np.ndarray
    first: np.ndarray
    second: np.ndarray


def window_indices(n_samples: int, half_width: int) -> np.ndarray:
    """Index windows, shape (N, W) with ``W = min(N, 2 half_width + 1)``.

    Row i holds the W samples nearest to i, centred where possible and shifted inward at
    the ends.
    """
    width = min(n_samples, 2 * half_width + 1)
    starts = np.clip(np.arange(n_samples) - half_width, 0, n_samples - width)
    return starts[:, None] + np.arange(width)[None, :]


def local_polynomial_derivatives(t: np.ndarray, y: np.ndarray, half_width: int = 25,
                                 degree: int = 3) -> SmoothedDerivatives:
    """Smoothed value, first and second derivative of ``y(t)``.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Strictly increasing sample times, s.
    y : ndarray, shape (N,)
        Samples, any unit U.
    half_width : int
        Samples either side of each point in its fit window, >= 1.
    degree : int
        Polynomial degree, 2 <= degree < window width (the second derivative needs 2).

    Returns
    -------
    SmoothedDerivatives
        ``value`` (U), ``first`` (U/s), ``second`` (U/s^2), each shape (N,).

    Raises
    ------
    ValueError
        Mismatched or too short arrays, non-increasing times, bad window or degree.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or t.shape != y.shape:
        raise ValueError(f"t and y must be 1-D of one length, got {t.shape} and {y.shape}")
    if half_width < 1 or degree < 2:
        raise ValueError(f"need half_width >= 1 and degree >= 2, got {half_width}, {degree}")
    if len(t) < degree + 1:
        raise ValueError(f"{len(t)} samples cannot fit a degree-{degree} polynomial")
    if not np.all(np.diff(t) > 0.0):
        raise ValueError("sample times must be strictly increasing")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise ValueError("samples must be finite")
    windows = window_indices(len(t), half_width)
    if windows.shape[1] <= degree:
        raise ValueError(f"window of {windows.shape[1]} samples is too short for degree "
                         f"{degree}")
    offsets = t[windows] - t[:, None]
    # Offsets scaled to about [-1, 1] keep the Vandermonde matrices well conditioned.
    scale = np.max(np.abs(offsets), axis=1, keepdims=True)
    powers = (offsets / scale)[:, :, None] ** np.arange(degree + 1)[None, None, :]
    q, r = np.linalg.qr(powers)
    rhs = np.einsum("nwk,nw->nk", q, y[windows])
    coefficients = np.linalg.solve(r, rhs[:, :, None])[:, :, 0]
    s = scale[:, 0]
    return SmoothedDerivatives(coefficients[:, 0], coefficients[:, 1] / s,
                               2.0 * coefficients[:, 2] / s ** 2)
