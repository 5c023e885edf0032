"""Feature rows gathered from a column-major (F, U) table, with a backward that is a scatter along columns.

Each mapping iteration gathers 8 corner rows per sample from a frame-local feature table and, backwards,
adds every sample's gradient into the rows it read. Torch's own `index_select` backward on a row-major
(U, F) table is a scatter over (N, F) elements that runs one element at a time on the CPU: 1.6 ms for
the 32 k corner reads of a 4096-sample batch into 170 k rows of 3 features (2 cores), 45 % of the whole
forward/backward of a level. The same sums as one `index_add_` per feature row of the transposed (F, U)
table take 0.27 ms. The forward is the same gather either way. Keeping the frame-local tables in that
layout and gathering through `gather_columns` buys the fast backward without a transpose per iteration.
"""

from __future__ import annotations

import torch


class _GatherColumns(torch.autograd.Function):
    """table (F, U), index (N,) -> table[:, index] (F, N); gradient: index_add_ along the columns."""

    @staticmethod
    def forward(ctx, table: torch.Tensor, index: torch.Tensor) -> torch.Tensor:  # noqa: ANN001
        ctx.save_for_backward(index.long())  # index_add_ with an int32 index is 12x slower (3.3 vs 0.27 ms)
        ctx.columns = table.shape[1]
        return table.index_select(1, index)

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> tuple[torch.Tensor, None]:  # noqa: ANN001
        (index,) = ctx.saved_tensors
        out = grad.new_zeros((grad.shape[0], ctx.columns))
        return out.index_add_(1, index, _contiguous_rows(grad)), None


def _contiguous_rows(grad: torch.Tensor) -> torch.Tensor:
    """(F, N) `grad` made contiguous. The decoder's input order leaves it feature-minor in memory, and
    `contiguous()` transposes that at a quarter of the speed of stacking its F rows (0.24 vs 0.07 ms for
    3 x 32 k)."""
    return grad if grad.is_contiguous() else torch.stack(grad.unbind(0))


def gather_columns(table: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """`table[:, index]` for a (F, U) table and (N,) int32 or int64 index, differentiable in `table`."""
    return _GatherColumns.apply(table, index)


def gathered_corners(table: torch.Tensor, corners: torch.Tensor) -> torch.Tensor:
    """(F, B, 8) features of the (B, 8) corner columns of a (F, U) table, the layout
    `NeuralField.decode_gathered` takes: weighting them there keeps the backward's gradient contiguous
    (a (B, 8, F) view of the same gather made every backward copy it, 0.3 ms per level and iteration)."""
    return gather_columns(table, corners.reshape(-1)).view(table.shape[0], *corners.shape)
