"""The neural field: sparse octree corner features per level (`SparseGrid`) decoded by per-level MLPs
(`NeuralField`). Knows nothing about poses, scans or files."""

from nfslam.field.grid import CORNER_OFFSETS, SparseGrid
from nfslam.field.neural_field import Decoder, FieldOutput, NeuralField

__all__ = ["CORNER_OFFSETS", "Decoder", "FieldOutput", "NeuralField", "SparseGrid"]
