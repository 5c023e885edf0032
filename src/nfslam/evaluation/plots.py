"""The `ate.png` figure: where along the path the estimate goes wrong, as in the paper's Fig. 3.

Left: top view of ground truth and aligned estimate on the two axes with the largest ground-truth extent
(x–z for KITTI's camera frame, x–y for a LiDAR frame), the estimate coloured by position error with a
colour bar. Right: the position error over distance travelled. Matplotlib's Agg backend, so it works on
machines without a display; written under a temporary name and renamed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nfslam.evaluation.ate import AteResult
from nfslam.results import atomic_path

AXIS_NAMES = "xyz"


def top_view_axes(xyz: np.ndarray) -> tuple[int, int]:
    """The two coordinate axes with the largest extent, in x, y, z order."""
    extent = np.ptp(xyz, axis=0)
    a, b = sorted(np.argsort(extent)[-2:])
    return int(a), int(b)


def plot_ate(result: AteResult, path: Path, title: str | None = None) -> Path:
    """Write the two-panel ATE figure for `result` to `path` (PNG)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    path = Path(path)
    a, b = top_view_axes(result.gt_xyz)
    gt, est, err = result.gt_xyz, result.est_xyz, result.errors

    fig, (ax_map, ax_err) = plt.subplots(1, 2, figsize=(13, 5.5), gridspec_kw={"width_ratios": [1.2, 1]})
    ax_map.plot(gt[:, a], gt[:, b], "--", color="0.45", lw=1.2, label="ground truth")
    norm = plt.Normalize(0.0, max(float(err.max()), 1e-9))
    if len(est) >= 2:
        seg = np.stack([est[:-1][:, [a, b]], est[1:][:, [a, b]]], axis=1)
        lines = LineCollection(seg, cmap="jet", norm=norm, linewidths=2.0, label="estimate")
        lines.set_array(0.5 * (err[:-1] + err[1:]))
        ax_map.add_collection(lines)
        mappable = lines
    else:
        mappable = ax_map.scatter(est[:, a], est[:, b], c=err, cmap="jet", norm=norm, label="estimate")
    fig.colorbar(mappable, ax=ax_map, label="position error [m]")
    ax_map.scatter(gt[0, a], gt[0, b], marker="o", color="k", zorder=3, label="start")
    ax_map.set_xlabel(f"{AXIS_NAMES[a]} [m]")
    ax_map.set_ylabel(f"{AXIS_NAMES[b]} [m]")
    ax_map.set_aspect("equal", adjustable="datalim")
    ax_map.autoscale_view()
    ax_map.grid(alpha=0.3)
    ax_map.legend(loc="best", fontsize="small")
    ax_map.set_title(f"top view ({result.align} aligned)")

    ax_err.plot(result.distances, err, color="tab:red", lw=1.0)
    ax_err.axhline(result.ate["rmse"], color="k", ls=":", lw=1.0, label=f"RMSE {result.ate['rmse']:.3f} m")
    ax_err.set_xlabel("distance travelled [m]")
    ax_err.set_ylabel("position error [m]")
    ax_err.set_ylim(bottom=0.0)
    ax_err.grid(alpha=0.3)
    ax_err.legend(loc="best", fontsize="small")
    ax_err.set_title("error over distance")

    pct = result.ate_percent
    fig.suptitle(
        (title or result.pair.name)
        + f" — ATE {result.ate['rmse']:.3f} m"
        + (f" ({pct:.2f} % of {result.path_length:.0f} m)" if pct is not None else "")
    )
    fig.tight_layout()
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=120, format="png")
    finally:
        plt.close(fig)
    return path
