"""Weighted corner features read from a column-major (F, U) table, as one autograd step each way.

Each mapping iteration reads 8 corner rows per sample from a frame-local feature table, weights them by
the sample's trilinear weights and hands them to the level's MLP in (corner, feature) order; backwards,
it adds every sample's weighted gradient into the rows it read. Torch's own `index_select` backward on a
row-major (U, F) table is a scatter over (N, F) elements that runs one element at a time on the CPU: 1.6 ms
for the 32 k corner reads of a 4096-sample batch into 170 k rows of 3 features (2 cores), 45 % of the whole
forward/backward of a level. The same sums as one `index_add_` per feature row of the transposed (F, U)
table take 0.27 ms, so the frame-local tables are kept in that layout.

Done as separate autograd operations (gather, weight, reorder), the read takes three passes over the
batch's 8·F numbers per sample forwards and three backwards; `weighted_corners` takes two forwards (the
gather, then the weighting written straight into the MLP's input order) and one backwards (the weighting
read in that order, written in the table's), before the scatter. The values and gradients are the same
products and the same sums in the same order: bit-identical to the separate operations.
"""

from __future__ import annotations

import torch


class _WeightedCorners(torch.autograd.Function):
    """table (F, U), corners (B, 8), weights (B, 8) -> (B, 8, F): table[f, corners[b, c]] · weights[b, c]."""

    @staticmethod
    def forward(ctx, table: torch.Tensor, corners: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:  # noqa: ANN001
        index = corners.reshape(-1)
        features, batch = table.shape[0], corners.shape[0]
        gathered = table.index_select(1, index).view(features, batch, 8)
        out = torch.empty((batch, 8, features), dtype=table.dtype, device=table.device)
        torch.mul(gathered.permute(1, 2, 0), weights[..., None], out=out)
        ctx.save_for_backward(index.long(), weights)  # index_add_ with an int32 index is 12x slower
        ctx.columns = table.shape[1]
        return out

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> tuple[torch.Tensor, None, None]:  # noqa: ANN001
        index, weights = ctx.saved_tensors
        batch, _, features = grad.shape
        weighted = torch.empty((features, batch, 8), dtype=grad.dtype, device=grad.device)
        torch.mul(grad.permute(2, 0, 1), weights, out=weighted)
        out = grad.new_zeros((features, ctx.columns))
        return out.index_add_(1, index, weighted.view(features, -1)), None, None


def weighted_corners(table: torch.Tensor, corners: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """(B, 8, F) corner features of a (F, U) table at the (B, 8) corner columns (int32 or int64), times
    the (B, 8) trilinear weights: what `NeuralField.decode_weighted` takes. Differentiable in `table`."""
    return _WeightedCorners.apply(table, corners, weights)
