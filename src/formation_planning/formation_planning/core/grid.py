"""Grid geometry and the 8-connected grid graph shared by the global and local planners."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

SQRT2 = float(np.sqrt(2.0))
# 8-neighbour offsets (d_row, d_col); row = y, col = x.
OFFSETS = np.array([(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)], dtype=np.int64)
STEP = np.hypot(OFFSETS[:, 0], OFFSETS[:, 1])  # step length [cells]


@dataclass(frozen=True)
class GridSpec:
    """Row-major grid: cell (row, col) covers [x0 + col*res, x0 + (col+1)*res) x [y0 + row*res, ...)."""

    origin_x: float  # [m] x of the cell [0, 0] corner
    origin_y: float  # [m]
    resolution: float  # [m/cell]
    width: int  # [cells] columns (x)
    height: int  # [cells] rows (y)

    @property
    def cells(self) -> int:
        """Return the number of cells."""
        return self.width * self.height

    @property
    def shape(self) -> tuple[int, int]:
        """Return (height, width)."""
        return self.height, self.width

    def cell_of(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (row, col, inside) of points xy (..., 2) [m]."""
        xy = np.asarray(xy, dtype=float)
        col = np.floor((xy[..., 0] - self.origin_x) / self.resolution).astype(np.int64)
        row = np.floor((xy[..., 1] - self.origin_y) / self.resolution).astype(np.int64)
        inside = (col >= 0) & (col < self.width) & (row >= 0) & (row < self.height)
        return row, col, inside

    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the cell centres' coordinates along the columns (width,) and the rows (height,) [m]."""
        return (self.origin_x + (np.arange(self.width) + 0.5) * self.resolution,
                self.origin_y + (np.arange(self.height) + 0.5) * self.resolution)

    def centres(self) -> np.ndarray:
        """Return cell centres (height, width, 2) [m]."""
        gx, gy = np.meshgrid(*self.axes())
        return np.stack([gx, gy], axis=-1)

    def centre_of(self, row: np.ndarray, col: np.ndarray) -> np.ndarray:
        """Return the centres (..., 2) [m] of cells (row, col)."""
        return np.stack([self.origin_x + (np.asarray(col) + 0.5) * self.resolution,
                         self.origin_y + (np.asarray(row) + 0.5) * self.resolution], axis=-1)

    @staticmethod
    def around(cx: float, cy: float, size_x: float, size_y: float, resolution: float) -> 'GridSpec':
        """Return a grid of size [m] x [m] centred on (cx, cy)."""
        w = int(round(size_x / resolution))
        h = int(round(size_y / resolution))
        return GridSpec(cx - 0.5 * w * resolution, cy - 0.5 * h * resolution, resolution, w, h)


class GridGraph:
    """8-connected grid graph in CSR form, built once per shape, re-weighted per cost field.

    Edge u -> v has weight step(u, v) * cost[v] (paper eq. 15 with the cost of the cell entered);
    blocked cells (cost inf) make every edge into them inf (never relaxed). Diagonal moves need
    only both end cells free (no corner-cutting check, like pyastar2d and scipy.ndimage.label
    with a 3x3 structure, so labelling and path search agree on connectivity). The grid is padded
    with one ring of blocked cells so every node has exactly 8 edges (regular CSR, no masking).
    """

    def __init__(self, height: int, width: int, diagonal: float = SQRT2) -> None:
        self.height, self.width = height, width
        self.pw = width + 2
        n = (height + 2) * self.pw
        self.n = n
        self.offsets = (OFFSETS[:, 0] * self.pw + OFFSETS[:, 1]).astype(np.int64)  # node id steps (8,)
        nb = np.arange(n, dtype=np.int32).reshape(n, 1) + self.offsets.astype(np.int32)
        np.clip(nb, 0, n - 1, out=nb)
        self.indices = nb.reshape(-1)
        self.edge_step = np.where(np.abs(OFFSETS).sum(1) == 2, diagonal, 1.0)  # step length per offset (8,)
        self.indptr = np.arange(0, 8 * n + 1, 8, dtype=np.int32)
        # Node costs with a margin of one padded row + 1 on both ends: neighbour k of every node is
        # then the slice shifted by offsets[k] (no gather); out-of-range neighbours read inf.
        self._margin = self.pw + 1
        self._padded = np.full(n + 2 * self._margin, np.inf)

    def node(self, row: np.ndarray, col: np.ndarray) -> np.ndarray:
        """Return graph node ids of cells (row, col)."""
        return (np.asarray(row) + 1) * self.pw + np.asarray(col) + 1

    def cell(self, node: np.ndarray) -> np.ndarray:
        """Return (k, 2) (row, col) of graph node ids."""
        node = np.asarray(node, dtype=np.int64)
        return np.stack([node // self.pw - 1, node % self.pw - 1], axis=-1)

    def unpad(self, values: np.ndarray) -> np.ndarray:
        """Return per-node values (n,) as a (H, W) grid."""
        return np.asarray(values).reshape(self.height + 2, self.pw)[1:-1, 1:-1]

    def weighted(self, cost: np.ndarray, geometric: bool = False) -> sparse.csr_matrix:
        """Return the CSR graph for cell costs (H, W) (inf = blocked); geometric: step*(c_u+c_v)/2.

        Each call returns a new matrix (callers may keep it); only the cost scratch is reused.
        """
        m, n = self._margin, self.n
        self._padded[m:m + n].reshape(self.height + 2, self.pw)[1:-1, 1:-1] = cost
        own = self._padded[m:m + n]
        data = np.empty((n, 8))
        for k, (off, step) in enumerate(zip(self.offsets, self.edge_step)):
            entered = self._padded[m + off:m + off + n]
            if geometric:
                np.add(own, entered, out=data[:, k])
                data[:, k] *= 0.5 * step
            else:
                np.multiply(entered, step, out=data[:, k])
        return sparse.csr_matrix((data.reshape(-1), self.indices, self.indptr), shape=(n, n))


def block_reduce(values: np.ndarray, factor: int, ufunc: np.ufunc, fill) -> np.ndarray:
    """Return ufunc (np.minimum, np.maximum, np.logical_or) over factor x factor blocks of values (H, W) from [0, 0].

    The grid is padded with fill to whole blocks: (ceil(H/f), ceil(W/f)). factor^2 strided ufunc
    calls: numpy's min over axes (1, 3) of the 4-d block view took 0.8 ms at 200 x 200, this 0.03 ms.
    """
    a = np.asarray(values)
    f = int(factor)
    if f <= 1:
        return a.copy()
    h, w = a.shape
    hp, wp = -(-h // f) * f, -(-w // f) * f
    if (hp, wp) != (h, w):
        pad = np.full((hp, wp), fill, dtype=np.result_type(a, np.asarray(fill)))
        pad[:h, :w] = a
        a = pad
    out = a[0::f, 0::f].copy()
    for i in range(f):
        for j in range(f):
            if i or j:
                ufunc(out, a[i::f, j::f], out=out)
    return out


def path_from_predecessors(pred: np.ndarray, start: int, goal: int) -> np.ndarray:
    """Return the cell indices from start to goal following scipy predecessors (empty if none)."""
    if goal != start and pred[goal] < 0:
        return np.zeros(0, dtype=np.int64)
    out = [goal]
    cur = goal
    while cur != start:
        cur = int(pred[cur])
        out.append(cur)
    return np.asarray(out[::-1], dtype=np.int64)


def path_corners(cells_rc: np.ndarray) -> np.ndarray:
    """Return the indices (k',) of a cell path's (k, 2) cells where its step changes, first and last included.

    The same polyline with fewer points: the cells left out lie on a straight run between two kept ones.
    """
    rc = np.asarray(cells_rc).reshape(-1, 2)
    if len(rc) < 3:
        return np.arange(len(rc))
    step = np.diff(rc, axis=0)
    turn = np.any(step[1:] != step[:-1], axis=1)
    return np.flatnonzero(np.concatenate([[True], turn, [True]]))


def path_cost(cells_rc: np.ndarray, cost: np.ndarray, diagonal: float = SQRT2, geometric: bool = False) -> float:
    """Return sum_k step(c_{k-1}, c_k) * cost(c_k) [cells] of a path (k, 2) (paper eq. 15)."""
    rc = np.asarray(cells_rc, dtype=np.int64)
    if len(rc) < 2:
        return 0.0
    d = np.abs(np.diff(rc, axis=0)).sum(1)
    step = np.where(d == 2, diagonal, 1.0)
    c = np.asarray(cost, dtype=float)
    cv = c[rc[1:, 0], rc[1:, 1]]
    if geometric:
        cv = 0.5 * (cv + c[rc[:-1, 0], rc[:-1, 1]])
    return float(np.sum(step * cv))
