"""The unrolled Cholesky factorisation and forward substitution."""

from __future__ import annotations

import torch

from tableclean.learning.small_linalg import cholesky_small, solve_lower_small


def test_cholesky_and_solve_match_torch_linalg() -> None:
    gen = torch.Generator().manual_seed(0)
    for n in (1, 2, 3, 5):
        a = torch.randn(7, 4, n, n, generator=gen, dtype=torch.float64)
        spd = a @ a.transpose(-1, -2) + 0.1 * torch.eye(n, dtype=torch.float64)
        chol = cholesky_small(spd)
        torch.testing.assert_close(chol, torch.linalg.cholesky(spd), rtol=0, atol=1e-12)
        rhs = torch.randn(7, 4, n, generator=gen, dtype=torch.float64)
        expected = torch.linalg.solve_triangular(chol, rhs[..., None], upper=False)[..., 0]
        torch.testing.assert_close(solve_lower_small(chol, rhs), expected, rtol=0, atol=1e-10)


def test_solve_broadcasts_one_factor_over_many_right_hand_sides() -> None:
    chol = torch.tensor([[2.0, 0.0], [1.0, 3.0]], dtype=torch.float64)
    rhs = torch.randn(10, 2, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    z = solve_lower_small(chol, rhs)
    torch.testing.assert_close(z @ chol.T, rhs)
