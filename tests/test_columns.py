"""The weighted corner read of the mapper's column-major frame-local tables: the same values and gradients
as torch's own gather, weighting and layout."""

import torch

from nfslam.field import NeuralField
from nfslam.mapping.columns import weighted_corners


def _reference(table: torch.Tensor, corners: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """The same read as separate torch operations on the row-major (U, F) table."""
    return table.index_select(0, corners.reshape(-1).long()).view(*corners.shape, -1) * weights[..., None]


def test_weighted_corners_matches_torch_with_repeated_rows() -> None:
    gen = torch.Generator().manual_seed(3)
    table = torch.randn((40, 3), generator=gen)
    corners = torch.randint(0, 40, (500, 8), generator=gen)  # 4000 reads of 40 rows: each read many times
    weights = torch.rand((500, 8), generator=gen)
    upstream = torch.randn((500, 8, 3), generator=gen)
    rows = table.clone().requires_grad_(True)
    _reference(rows, corners, weights).backward(upstream)
    for dtype in (torch.int64, torch.int32):
        columns = table.T.contiguous().requires_grad_(True)
        out = weighted_corners(columns, corners.to(dtype), weights)
        out.backward(upstream)
        assert out.shape == (500, 8, 3)
        assert torch.equal(out.detach(), _reference(table, corners, weights))
        torch.testing.assert_close(columns.grad.T, rows.grad, rtol=1e-6, atol=1e-6)
        assert columns.grad.abs().sum() > 0


def test_decode_weighted_equals_decode_for_both_corner_inputs() -> None:
    gen = torch.Generator().manual_seed(5)
    table = torch.randn((64, 3), generator=gen)
    corners = torch.randint(0, 64, (32, 8), generator=gen)
    weights = torch.rand((32, 8), generator=gen)
    for mode in ("concat", "sum"):
        field = NeuralField(resolution=0.5, levels=2, corner_inputs=mode)
        expected = field.decode(1, table[corners], weights)
        got = field.decode_weighted(1, weighted_corners(table.T.contiguous(), corners, weights))
        torch.testing.assert_close(got, expected)
