"""The column-major gather of the mapper's frame-local tables: same values and gradients as torch's own."""

import torch

from nfslam.mapping.columns import gather_columns, gathered_corners


def test_gather_columns_matches_index_select_with_repeated_rows() -> None:
    gen = torch.Generator().manual_seed(3)
    table = torch.randn((40, 3), generator=gen)
    index = torch.randint(0, 40, (500,), generator=gen)  # 500 reads of 40 rows: every row read many times
    upstream = torch.randn((500, 3), generator=gen)
    rows = table.clone().requires_grad_(True)
    rows.index_select(0, index).backward(upstream)
    for dtype in (torch.int64, torch.int32):
        columns = table.T.contiguous().requires_grad_(True)
        out = gather_columns(columns, index.to(dtype))
        out.backward(upstream.T)  # a non-contiguous gradient, as the decoder's backward hands it
        assert torch.equal(out.detach(), table[index].T)
        torch.testing.assert_close(columns.grad.T, rows.grad, rtol=1e-6, atol=1e-6)
        assert columns.grad.abs().sum() > 0


def test_gathered_corners_is_the_row_layout_transposed() -> None:
    table = torch.arange(30, dtype=torch.float32).view(10, 3)
    corners = torch.tensor([[0, 1, 2, 3, 4, 5, 6, 7], [9, 9, 8, 8, 0, 0, 1, 1]])
    gathered = gathered_corners(table.T.contiguous(), corners)
    assert gathered.shape == (3, 2, 8)
    assert torch.equal(gathered.permute(1, 2, 0), table[corners])


def test_decode_gathered_equals_decode_for_both_corner_inputs() -> None:
    from nfslam.field import NeuralField

    gen = torch.Generator().manual_seed(5)
    features = torch.randn((64, 8, 3), generator=gen)
    weights = torch.rand((64, 8), generator=gen)
    for mode in ("concat", "sum"):
        field = NeuralField(resolution=0.5, levels=2, corner_inputs=mode)
        expected = field.decode(1, features, weights)
        got = field.decode_gathered(1, features.permute(2, 0, 1), weights)
        torch.testing.assert_close(got, expected)
