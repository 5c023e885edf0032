"""SemanticKITTI classes: raw `.label` ids → the 19 evaluated training classes, names and colours.

The table lives in one data file (`semantic_kitti.yaml`, the dataset's own definitions) rather than in
code, so it can be checked against the dataset's release line by line.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
import yaml

DATA_FILE = Path(__file__).with_name("semantic_kitti.yaml")
NUM_CLASSES = 20  # 0 = unlabeled (ignored in IoU) + 19 evaluated classes


@lru_cache(maxsize=1)
def _tables() -> dict:
    return yaml.safe_load(DATA_FILE.read_text())


@lru_cache(maxsize=1)
def learning_lut() -> np.ndarray:
    """Look-up table over raw semantic ids (0..65535) → training class (unknown ids → 0)."""
    lut = np.zeros(1 << 16, dtype=np.int64)
    for raw, train in _tables()["learning_map"].items():
        lut[int(raw)] = int(train)
    return lut


def to_train_ids(labels: np.ndarray) -> np.ndarray:
    """Raw uint32 labels (semantic id in the low 16 bits) → training classes 0..19."""
    return learning_lut()[np.asarray(labels, dtype=np.uint32) & 0xFFFF]


def class_names() -> list[str]:
    t = _tables()
    return [t["labels"][t["learning_map_inv"][c]] for c in range(NUM_CLASSES)]


def class_colors() -> np.ndarray:
    """(20, 3) float RGB in [0, 1] per training class, SemanticKITTI's visualiser colours."""
    t = _tables()
    rgb = [t["color_map_rgb"][t["learning_map_inv"][c]] for c in range(NUM_CLASSES)]
    return np.asarray(rgb, dtype=np.float64) / 255.0
