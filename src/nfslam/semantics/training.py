"""What the mapper needs to learn classes: a label per down-sampled scan point, and the semantic loss.

Kept apart from `mapping/` so that the mapper only routes tensors; everything that knows what a class
encoding is lives here, next to the class table.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
import torch.nn.functional as F

from nfslam.geometry import voxel_keys
from nfslam.semantics.classes import NUM_CLASSES

if TYPE_CHECKING:
    from nfslam.field import NeuralField

IGNORE = -1  # a sample without a class (free space, replay, "unlabeled" points)


def voxel_mode_labels(points: torch.Tensor, labels: torch.Tensor, size: float) -> torch.Tensor:
    """The most frequent training class per voxel of edge `size`, in the order of
    `nfslam.geometry.voxel_downsample(points, size)`'s output (both group by sorted voxel key).

    Class 0 ("unlabeled") only wins a voxel that holds nothing else, so a few outliers do not erase an
    object's label. Batched: one `unique` over (voxel, class) pairs and a scatter-max, no loop.
    """
    labels = labels.to(points.device, torch.long)
    if size <= 0 or points.shape[0] == 0:
        return labels
    keys, _ = voxel_keys(points, size)
    _, inverse = torch.unique(keys, return_inverse=True)
    m = int(inverse.max()) + 1
    pairs, counts = torch.unique(inverse * NUM_CLASSES + labels, return_counts=True)
    voxel, cls = pairs // NUM_CLASSES, pairs % NUM_CLASSES
    score = torch.where(cls == 0, torch.zeros_like(counts), counts) * NUM_CLASSES + cls
    best = torch.zeros(m, dtype=torch.long, device=points.device)
    best.scatter_reduce_(0, voxel, score, reduce="amax")
    return best % NUM_CLASSES


def sample_labels(
    hit_labels: torch.Tensor, kind: torch.Tensor, per_point: int, labelled_kinds: tuple[int, ...]
) -> torch.Tensor:
    """(S,) class of every ray sample: its hit's class for the kinds near the surface, IGNORE for the
    others (free space says nothing about a class) and for unlabeled hits. `sample_rays` lays samples out
    hit by hit, `per_point` each, so sample i belongs to hit i // per_point."""
    labels = hit_labels.repeat_interleave(per_point)
    near = torch.zeros_like(labels, dtype=torch.bool)
    for k in labelled_kinds:  # two or three kinds, not a loop over samples
        near |= kind == k
    return torch.where(near & (labels > 0), labels, torch.full_like(labels, IGNORE))


def semantic_loss(field: NeuralField, head: torch.Tensor, target: torch.Tensor, loss: str) -> torch.Tensor:
    """Loss of the semantic head's output `head` (Q, D) for classes `target` (Q,).

    "mse" is the paper's: the squared error to the encoded label (the one-hot vector, or the class's code
    for an embedding, which then stays at its random initial value: regressing onto learnable codes would
    let them collapse to one point). "ce" is cross-entropy over the class scores (for an embedding the
    codes are learnt through it).
    """
    if loss == "ce":
        return F.cross_entropy(field.class_scores(head), target)
    if loss != "mse":
        raise ValueError(f"semantic loss must be 'mse' or 'ce', not {loss!r}")
    if field.semantic_codes is None:
        encoded = F.one_hot(target, field.semantic_classes).to(head.dtype)
    else:
        encoded = field.semantic_codes.detach()[target]
    return F.mse_loss(head, encoded)
