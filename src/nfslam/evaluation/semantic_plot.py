"""Top view of a class-labelled mesh (the paper's Fig. 1, seen from above), as a PNG.

Vertices are drawn in SemanticKITTI's colours, lowest first so that roofs, trees and poles stay visible
over the road; matplotlib's Agg backend, so it works headless.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nfslam.errors import InputError
from nfslam.semantics import class_colors, class_names


def plot_semantic_top_view(vertices: np.ndarray, labels: np.ndarray, path: Path, title: str = "") -> Path:
    """Scatter the (V, 3) `vertices` seen from above, coloured by their (V,) classes; writes `path`."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    path = Path(path)
    if not path.parent.is_dir():
        raise InputError(path.parent, "folder for the semantic plot does not exist")
    order = np.argsort(vertices[:, 2], kind="stable")
    xyz, cls = vertices[order], labels[order].astype(np.int64)
    colors, names = class_colors(), class_names()
    extent = np.ptp(xyz[:, :2], axis=0).max() if len(xyz) else 1.0
    fig, ax = plt.subplots(figsize=(9, 9), dpi=150)
    ax.scatter(xyz[:, 0], xyz[:, 1], c=colors[cls], s=max(0.05, 40.0 / max(extent, 1.0)), linewidths=0)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    present, counts = np.unique(cls, return_counts=True)
    handles = [Patch(color=colors[c], label=f"{names[c]} ({n:,})") for c, n in zip(present, counts, strict=True)]
    ax.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
