"""linalg's traced linear algebra on numbers: the block LDL^T of a quasi-definite block-sparse matrix."""

import numpy as np

from raybot_fmu.linalg import block_ldl, block_ldl_solve, cholesky, cholesky_solve, elimination_pattern


def test_block_ldl_solves_a_quasi_definite_system_and_adds_the_fill_of_a_loop():
    """Nodes 0-3 positive definite (bodies), 4-7 negative definite (joints) with a loop (joint 7 couples bodies 0 and 3
    and is eliminated last, after the chain 0-4-1-5-2-6-3): block_ldl_solve equals numpy's dense solve, and the
    elimination adds exactly the fill of the loop: its joint coupled to every node eliminated after body 0."""
    rng = np.random.default_rng(0)
    sizes = [6, 6, 6, 6, 5, 5, 5, 3]
    order = [0, 4, 1, 5, 2, 6, 3, 7]  # elimination order: body, its joint to the next body, ...
    edges = {4: (0, 1), 5: (1, 2), 6: (2, 3), 7: (0, 3)}
    position = {node: k for k, node in enumerate(order)}
    diagonal, coupling, signs = [None] * 8, {}, [0] * 8
    for node in range(8):
        k = position[node]
        X = rng.standard_normal((sizes[node], sizes[node]))
        body = node < 4
        diagonal[k] = (X @ X.T + sizes[node] * np.eye(sizes[node])) * (1 if body else -1e-3)
        signs[k] = 1 if body else -1
    for joint, bodies in edges.items():
        for b in bodies:
            i, k = sorted((position[joint], position[b]), reverse=True)
            coupling[(i, k)] = rng.standard_normal((sizes[order[i]], sizes[order[k]]))
    offsets = np.cumsum([0] + [sizes[n] for n in order])
    K = np.zeros((offsets[-1], offsets[-1]))
    for k, d in enumerate(diagonal):
        K[offsets[k]:offsets[k + 1], offsets[k]:offsets[k + 1]] = d
    for (i, k), block in coupling.items():
        K[offsets[i]:offsets[i + 1], offsets[k]:offsets[k + 1]] = block
        K[offsets[k]:offsets[k + 1], offsets[i]:offsets[i + 1]] = block.T
    b = rng.standard_normal(offsets[-1])
    L, W = block_ldl(diagonal, coupling, signs)
    z = np.concatenate(block_ldl_solve(L, W, signs, [b[offsets[k]:offsets[k + 1]] for k in range(8)])).astype(float)
    expected = np.linalg.solve(K, b)
    assert np.abs(z - expected).max() <= 1e-12 * np.abs(expected).max()
    fill = {(i, k) for k, later in enumerate(elimination_pattern(8, coupling)) for i in later} - set(coupling)
    assert fill == {(7, 1), (7, 2), (7, 3), (7, 4), (7, 5)}  # the loop's joint (last) with every node of the path


def test_cholesky_solve_equals_the_dense_solve():
    rng = np.random.default_rng(2)
    X = rng.standard_normal((7, 7))
    A = X @ X.T + 7 * np.eye(7)
    b = rng.standard_normal(7)
    x = cholesky_solve(cholesky(A.astype(object)), b.astype(object)).astype(float)
    assert np.abs(x - np.linalg.solve(A, b)).max() <= 1e-13 * np.abs(np.linalg.solve(A, b)).max()
