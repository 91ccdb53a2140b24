"""Cholesky factorisation and triangular solves for many small matrices in torch.

GMR and the paper-1 loss work on tens of thousands of 1 x 1 to 3 x 3
matrices. ``torch.linalg`` dispatches one LAPACK call per matrix there,
which costs microseconds each; these functions instead loop over the D
rows in Python and do each step as one elementwise operation over the whole
batch. They are exact Cholesky-Banachiewicz and forward substitution, and
differentiable through autograd. Use them for D up to about 8.
"""

from __future__ import annotations

import torch


def cholesky_small(matrices: torch.Tensor, diagonal_shift: torch.Tensor | None = None) -> torch.Tensor:
    """Lower Cholesky factors of symmetric positive definite matrices.

    Only the lower triangle of the input is read. A non-positive pivot gives
    NaN in that factor, as ``torch.linalg.cholesky_ex`` would; callers keep
    the matrices well conditioned.

    Args:
        matrices: (..., D, D) symmetric positive definite matrices A.
        diagonal_shift: (...,) optional c: factor A + c I instead, without forming it.

    Returns:
        (..., D, D) lower-triangular L with L L^T = A (+ c I).
    """
    n = matrices.shape[-1]
    # unbind rather than index: its backward is one stack, not one zero-filled copy per entry
    a = [row.unbind(-1) for row in matrices.unbind(-2)]
    entries: list[list[torch.Tensor]] = [[] for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            acc = a[i][j] if i != j or diagonal_shift is None else a[i][j] + diagonal_shift
            for k in range(j):
                acc = acc - entries[i][k] * entries[j][k]
            entries[i].append(torch.sqrt(acc) if i == j else acc / entries[j][j])
    zero = torch.zeros_like(matrices[..., 0, 0])
    rows = [torch.stack(entries[i] + [zero] * (n - 1 - i), dim=-1) for i in range(n)]
    return torch.stack(rows, dim=-2)


def solve_lower_small(scale_tril: torch.Tensor, rhs: torch.Tensor) -> torch.Tensor:
    """Solve L z = b by forward substitution, broadcasting L against b.

    Args:
        scale_tril: (..., D, D) lower-triangular matrices with a non-zero diagonal.
        rhs: (..., D) right-hand sides; the leading dimensions broadcast with L's.

    Returns:
        (..., D) solutions z = L^{-1} b.
    """
    n = scale_tril.shape[-1]
    factor = [row.unbind(-1) for row in scale_tril.unbind(-2)]
    b = rhs.unbind(-1)
    solution: list[torch.Tensor] = []
    for i in range(n):
        acc = b[i]
        for k in range(i):
            acc = acc - factor[i][k] * solution[k]
        solution.append(acc / factor[i][i])
    return torch.stack(solution, dim=-1)
