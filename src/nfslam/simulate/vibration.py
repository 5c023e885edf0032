"""Roll and pitch vibration of the sensor: a random attitude jitter per frame, about the sensor origin.

Each frame's jitter is drawn from its own stream `default_rng([seed, 3, frame])`, keyed by the frame's index
in the whole drive (not in the written cut), so a cut of a run vibrates exactly like the same frames of the
full run. Between frames (motion distortion) the angles are interpolated linearly, so the attitude inside a
sweep is continuous and each frame's pose carries exactly its own draw.
"""

from __future__ import annotations

import numpy as np

_STREAM = 3  # the seed-sequence stream of the vibration draws (1: scan noise, 2: ground-truth sampling)


def frame_angles(seed: int, frames: np.ndarray, std_deg: float) -> np.ndarray:
    """(K, 2) roll and pitch in radians of the integer `frames` (one small generator per frame)."""
    draws = [np.random.default_rng([seed, _STREAM, int(k)]).standard_normal(2) for k in frames]
    return np.radians(std_deg * np.asarray(draws, float).reshape(-1, 2))


def angles_at(seed: int, index: np.ndarray, std_deg: float) -> np.ndarray:
    """(N, 2) roll and pitch at fractional frame indices, linear between frames, clamped at frame 0."""
    index = np.maximum(np.atleast_1d(np.asarray(index, float)), 0.0)
    lo = np.floor(index).astype(np.int64)
    keys, inverse = np.unique(np.concatenate([lo, lo + 1]), return_inverse=True)
    table = frame_angles(seed, keys, std_deg)
    a, b = table[inverse[: len(lo)]], table[inverse[len(lo) :]]
    w = (index - lo)[:, None]
    return np.where(w == 0.0, a, (1.0 - w) * a + w * b)


def rotations(angles: np.ndarray) -> np.ndarray:
    """(N, 3, 3) Rx(roll) @ Ry(pitch): the sensor rolls about its forward axis, pitches about its left."""
    roll, pitch = angles[:, 0], angles[:, 1]
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    zero, one = np.zeros_like(roll), np.ones_like(roll)
    rx = np.stack([one, zero, zero, zero, cr, -sr, zero, sr, cr], -1).reshape(-1, 3, 3)
    ry = np.stack([cp, zero, sp, zero, one, zero, -sp, zero, cp], -1).reshape(-1, 3, 3)
    return rx @ ry


def vibrate(poses: np.ndarray, seed: int, index: np.ndarray, std_deg: float) -> np.ndarray:
    """`poses` (N×4×4 or 4×4) with the jitter at frame indices `index` applied in the sensor frame."""
    if std_deg == 0.0:
        return poses
    single = poses.ndim == 2
    stack = poses[None] if single else poses
    out = stack.copy()
    out[:, :3, :3] = stack[:, :3, :3] @ rotations(angles_at(seed, index, std_deg))
    return out[0] if single else out
