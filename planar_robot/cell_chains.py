"""Which lattice cells a segment passes through: 4-connected cell chains, vectorized (numpy only).

Cell ``(I, J)`` covers ``[I, I + 1) x [J, J + 1)`` (points in cell units). A segment's chain
is the 4-connected chain of cells it passes through (Amanatides-Woo), start cell to end cell,
``|dI| + |dJ| + 1`` cells, each once; through a lattice corner it steps through the side cell
with the corner's index along the minor axis (the one it moves less along).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planar_robot._typing import Array

__all__ = ['Chains', 'chain_cells', 'trace']


class Chains(NamedTuple):
    """The chains of N segments as flat cell indices of a window of the lattice."""

    flat: NDArray[np.int64]  # (sum(length),) flat index (J - lo_J) width + (I - lo_I)
    length: NDArray[np.int64]  # (N,) cells per chain, |dI| + |dJ| + 1
    end: NDArray[np.int64]  # (N,) flat index of each segment's end cell (its chain's last)


def trace(q: Array, c: Array, lo: Sequence[int], width: int) -> Chains:
    """Chains of segments ``q[:, 0] -> q[:, 1]`` (lattice cell units) in a window.

    ``q`` ``(2, 2, N)``: (x, y), (start, end), segment, so per-segment values are contiguous
    rows; ``c = floor(q)``. Lattice cell ``lo`` has flat index 0, rows are ``width`` long.
    A chain is the cumulative sum of ``n`` major steps (``+-1`` or ``+-width``) and ``r``
    minor ones; minor step ``m`` is step ``k_m + m``, with ``k_m = ceil(u_m) - 1`` going up,
    ``floor(u_m)`` going down (``u_m``: where it crosses minor line m). Each step is decided
    once, from one number, so the chain ends in the end cell whatever the rounding.
    """
    d = q[:, 1] - q[:, 0]                               # (2, N)
    steep = np.abs(d[1]) > np.abs(d[0])
    # (component, [start point within its cell ([0, 1)), segment, cell span], N), then the
    # same for the (major, minor) components
    parts = np.empty((2, 3, steep.size))
    np.subtract(q[:, 0], c[:, 0], out=parts[:, 0])
    parts[:, 1] = d
    np.subtract(c[:, 1], c[:, 0], out=parts[:, 2])
    (frac_a, dq_a, _), (frac_b, dq_b, _) = axes = np.where(steep, parts[::-1], parts)
    n, r = np.abs(axes[:, 2]).astype(np.int64)           # cells to go along each
    sa, sb = np.where(axes[:, 2] < 0.0, -1.0, 1.0)       # direction along each
    # minor line m (0-based) is crossed u_m = h + g m major cells past the start column's
    # entry side, g = |da / db| >= 1. With v = s_b u, k_m = s_b ceil(v_m) - (s_b > 0): that
    # is ceil(u) - 1 going up, floor(u) going down; clipping v to [1, n + 1] (up) or [-n, 0]
    # (down) keeps 0 <= k_m <= n despite rounding
    ratio = np.divide(dq_a, dq_b, out=np.zeros(n.size), where=r > 0)
    up = sb > 0.0
    h = sa * frac_a + (sa < 0.0) + sa * ratio * (up - frac_b)
    length = n + r + 1
    start = np.cumsum(length) - length
    before = np.cumsum(r) - r                           # crossings of the beams before
    per_crossing = np.repeat(np.stack([                  # (7, R), one column per crossing
        sb * h, np.abs(ratio) * sb, np.where(up, 1.0, -n), np.where(up, n + 1.0, 0.0), sb,
        start + 1.0 - up - before, before]), r, axis=1)
    index = np.arange(per_crossing.shape[1], dtype=np.float64)
    v = index - per_crossing[6]                         # m, the crossing number in its beam
    v *= per_crossing[1]
    v += per_crossing[0]
    np.maximum(v, per_crossing[2], out=v)               # clip (np.clip costs more)
    np.minimum(v, per_crossing[3], out=v)
    np.ceil(v, out=v)
    # minor step m is step k_m + m + 1 of its chain: start + 1 - up + s_b ceil(v) + m
    v *= per_crossing[4]
    v += index
    v += per_crossing[5]
    major = 1 + (width - 1) * steep                     # cell strides along each: 1 or width
    minor = width - (width - 1) * steep
    steps = np.repeat(major * sa.astype(np.int64), length)
    steps[v.astype(np.int64)] = np.repeat(minor * sb.astype(np.int64), r)
    # (N,) flat indices of the first and end cells; each chain's first step jumps from the
    # previous chain's end cell to its first cell
    first, end = (c[0] + width * c[1] - (int(lo[0]) + width * int(lo[1]))).astype(np.int64)
    steps[start] = first
    steps[start[1:]] -= end[:-1]
    return Chains(np.cumsum(steps, out=steps), length, end)


def chain_cells(starts: ArrayLike, ends: ArrayLike) -> tuple[NDArray[np.intp], ...]:
    """``(M,)`` ``(beam, I, J)`` of the chain cells of ``(N, 2)`` ``starts -> ends`` (cells)."""
    q0 = np.asarray(starts, dtype=np.float64)
    q1 = np.asarray(ends, dtype=np.float64)
    if q0.ndim != 2 or q0.shape[1] != 2 or q1.shape != q0.shape:
        raise ValueError(f'starts and ends must both be (N, 2), got {q0.shape} and {q1.shape}')
    if not (np.all(np.isfinite(q0)) and np.all(np.isfinite(q1))):
        raise ValueError('starts and ends must be finite')
    if q0.shape[0] == 0:
        empty = np.zeros(0, dtype=np.intp)
        return empty, empty, empty
    q = np.stack([q0.T, q1.T], axis=1)                  # (2, 2, N): x, y; start, end
    c = np.floor(q)
    lo = [int(v) for v in c.reshape(2, -1).min(axis=1).tolist()]
    width = int(c[0].max()) + 1 - lo[0]
    chains = trace(q, c, lo, width)
    j, i = np.divmod(chains.flat, width)
    beam = np.repeat(np.arange(q0.shape[0]), chains.length)
    return beam.astype(np.intp), (i + lo[0]).astype(np.intp), (j + lo[1]).astype(np.intp)
