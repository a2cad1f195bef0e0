"""Small dense linear algebra written once for numpy floats and traced CasADi symbols alike.

The loops run over the matrix size (known while tracing); entries that are structural zeros (the
number 0.0) stay so, since CasADi folds 0 * x and x + 0: a sparse matrix keeps its sparsity in the
traced code without being declared sparse. Leading axes (...) are batched for floats.
"""

from __future__ import annotations

import numpy as np

from .spatial import symbolic


def _sqrt(x):
    """sqrt of a number or a traced scalar."""
    if isinstance(x, (int, float, np.floating)):
        return float(np.sqrt(x))
    import casadi
    return casadi.sqrt(x)


def inverse(A):
    """(A^-1, pivots) of square matrices A (..., n, n) by Gauss-Jordan elimination without pivoting:
    valid where every leading principal minor is nonzero (all symmetric positive definite A); pivots
    (..., n) are the eliminated diagonal entries (all > 0 exactly when a symmetric A is positive definite)."""
    n = np.shape(A)[-1]
    M = np.concatenate([np.asarray(A, dtype=object if symbolic(A) else float),
                        np.broadcast_to(np.eye(n), np.shape(A)).astype(object if symbolic(A) else float)], axis=-1)
    pivots = []
    for k in range(n):
        p = M[..., k, k]
        pivots.append(p)
        M[..., k, :] = M[..., k, :] / p[..., None]
        for i in range(n):
            if i != k:
                M[..., i, :] = M[..., i, :] - M[..., i, k][..., None] * M[..., k, :]
    return M[..., n:], np.stack(pivots, axis=-1)


def cholesky(A):
    """Lower-triangular L (object array) with L L^T = A (n, n) symmetric positive definite (its lower triangle is
    read); for traced entries (the engine's constraint systems)."""
    n = len(A)
    L = np.zeros((n, n), dtype=object)
    for j in range(n):
        L[j, j] = _sqrt(A[j, j] - sum((L[j, k] * L[j, k] for k in range(j)), 0.0))
        for i in range(j + 1, n):
            L[i, j] = (A[i, j] - sum((L[i, k] * L[j, k] for k in range(j)), 0.0)) / L[j, j]
    return L


def forward(L, b):
    """L^-1 b for lower-triangular L (n, n) and b (n,) or (n, m) (column by column); object arrays (structural zeros
    stay 0)."""
    if np.ndim(b) == 2:
        return np.stack([forward(L, column) for column in np.transpose(b)], axis=-1).reshape(np.shape(b))
    y = np.zeros(np.shape(b), dtype=object)
    for i in range(len(b)):
        y[i] = (b[i] - sum((L[i, k] * y[k] for k in range(i)), 0.0)) / L[i, i]
    return y


def backward(L, y):
    """L^-T y for lower-triangular L (n, n) and y (n,); object arrays."""
    n = len(y)
    x = np.zeros(np.shape(y), dtype=object)
    for i in reversed(range(n)):
        x[i] = (y[i] - sum((L[k, i] * x[k] for k in range(i + 1, n)), 0.0)) / L[i, i]
    return x


def cholesky_solve(L, b):
    """x with L L^T x = b (forward, then backward substitution); object arrays."""
    return backward(L, forward(L, b))


def elimination_pattern(n, keys):
    """For nodes 0..n-1 eliminated in index order with the nonzero blocks `keys` {(i, k): i > k}: the later nodes
    coupled to each node when it is eliminated (sorted lists), fill included."""
    later = [set() for _ in range(n)]
    for i, k in keys:
        later[k].add(i)
    for k in range(n):
        for i in later[k]:
            for j in later[k]:
                if j < i:
                    later[j].add(i)
    return [sorted(x) for x in later]


def block_ldl(diagonal, coupling, signs):
    """Block LDL^T of a symmetric block-sparse matrix K whose nodes are eliminated in index order (K quasi-definite:
    every pivot block s_k K_kk, Schur-updated by the nodes before it, positive definite for s_k = +1 or -1).

    diagonal[k] (n_k, n_k) and coupling {(i, k): K_ik (n_i, n_k)} for i > k (absent blocks are zero); eliminating k
    updates K_ij -= K_ik K_kk^-1 K_kj = s_k W_i^T W_j for the later nodes i >= j coupled to k
    (elimination_pattern), W_i = L_k^-1 K_ik^T with s_k K_kk = L_k L_k^T. Returns (L, W): L[k] and
    W[k] = {i: W_i}; object arrays."""
    diag = [np.array(d, dtype=object) for d in diagonal]
    off = {key: np.array(b, dtype=object) for key, b in coupling.items()}
    L, W = [], []
    for k, (s, later) in enumerate(zip(signs, elimination_pattern(len(diag), coupling))):
        L.append(cholesky(diag[k] if s > 0 else -diag[k]))
        W.append({i: forward(L[k], off.pop((i, k), np.zeros((len(diag[i]), len(diag[k])))).T) for i in later})
        for i in later:
            for j in later:
                if j > i:
                    continue
                product = W[k][i].T @ W[k][j]
                update = product if s > 0 else -product
                if i == j:
                    diag[i] = diag[i] - update
                else:
                    off[(i, j)] = off.get((i, j), 0.0) - update
    return L, W


def block_ldl_solve(L, W, signs, b):
    """z with K z = b (b: one vector (n_k,) per node) from block_ldl's (L, W): forward y_k = L_k^-1 b_k, b_i -= s_k W_i^T y_k
    over the later nodes i, then backward z_k = s_k L_k^-T (y_k - sum_i W_i z_i); object arrays."""
    b = [np.array(x, dtype=object) for x in b]
    y = []
    for k, s in enumerate(signs):
        y.append(forward(L[k], b[k]))
        for i, w in W[k].items():
            b[i] = b[i] - (w.T @ y[k] if s > 0 else -(w.T @ y[k]))
    z = [None] * len(y)
    for k in reversed(range(len(y))):
        x = backward(L[k], y[k] - sum((w @ z[i] for i, w in W[k].items()), np.zeros(len(y[k]))))
        z[k] = x if signs[k] > 0 else -x
    return z
