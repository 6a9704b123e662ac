"""Test-time instances: connected components of offset-shifted dynamic points in BEV.

PCAc runs DBSCAN on the shifted foreground; on ~300-point radar scans a dense core is rare, so
here every pair of shifted points closer than ``radius`` is linked (scipy k-d tree pairs) and the
connected components (``scipy.sparse.csgraph``) are the instances: single-linkage, DBSCAN with
``min_samples = 1``. Components with fewer than ``min_points`` points are dropped (no motion can
be fitted to one radar detection).
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree


def cluster(xy: np.ndarray, radius: float, min_points: int = 2) -> np.ndarray:
    """Instance id (0, 1, ...) of each BEV point (n, 2), -1 for points of dropped components."""
    n = len(xy)
    if n == 0:
        return np.zeros(0, np.int64)
    pairs = cKDTree(xy).query_pairs(radius, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, comp = connected_components(graph, directed=False)
    sizes = np.bincount(comp)
    keep = sizes[comp] >= min_points
    ids = np.unique(comp[keep])
    out = np.full(n, -1, np.int64)
    out[keep] = np.searchsorted(ids, comp[keep])
    return out


__all__ = ["cluster"]
