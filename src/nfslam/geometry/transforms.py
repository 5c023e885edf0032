"""Rigid transforms in torch, batched: applying a 4×4 pose, and the so(3)/se(3) exponential maps.

The mapper only applies known poses; the exponential maps are here for the pose optimiser, which updates
a pose by a small twist and needs gradients through the update.
"""

from __future__ import annotations

import numpy as np
import torch


def transform_points(T: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """`T` (4, 4) applied to `points` (N, 3): R p + t, in the points' dtype."""
    T = T.to(points.dtype)
    return points @ T[:3, :3].T + T[:3, 3]


def so3_hat(w: torch.Tensor) -> torch.Tensor:
    """(..., 3) → (..., 3, 3) skew-symmetric matrices with hat(w) v = w × v."""
    z = torch.zeros_like(w[..., 0])
    wx, wy, wz = w[..., 0], w[..., 1], w[..., 2]
    return torch.stack((z, -wz, wy, wz, z, -wx, -wy, wx, z), dim=-1).reshape(*w.shape[:-1], 3, 3)


def so3_exp(w: torch.Tensor) -> torch.Tensor:
    """Rodrigues' formula, (..., 3) → (..., 3, 3); a Taylor series near zero keeps gradients finite."""
    theta2 = (w * w).sum(-1, keepdim=True)[..., None]
    theta = torch.sqrt(theta2.clamp_min(1e-24))
    small = theta2 < 1e-8
    a = torch.where(small, 1 - theta2 / 6, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24, (1 - torch.cos(theta)) / theta2.clamp_min(1e-24))
    K = so3_hat(w)
    eye = torch.eye(3, dtype=w.dtype, device=w.device).expand(K.shape)
    return eye + a * K + b * (K @ K)


def se3_exp(xi: torch.Tensor) -> torch.Tensor:
    """Twist (..., 6) = (translation ρ, rotation ω) → (..., 4, 4) pose [R, V ρ; 0, 1]."""
    rho, w = xi[..., :3], xi[..., 3:]
    theta2 = (w * w).sum(-1, keepdim=True)[..., None]
    theta = torch.sqrt(theta2.clamp_min(1e-24))
    small = theta2 < 1e-8
    b = torch.where(small, 0.5 - theta2 / 24, (1 - torch.cos(theta)) / theta2.clamp_min(1e-24))
    c = torch.where(small, 1.0 / 6 - theta2 / 120, (theta - torch.sin(theta)) / (theta2 * theta).clamp_min(1e-24))
    K = so3_hat(w)
    eye = torch.eye(3, dtype=xi.dtype, device=xi.device).expand(K.shape)
    R = so3_exp(w)
    V = eye + b * K + c * (K @ K)
    T = torch.zeros((*xi.shape[:-1], 4, 4), dtype=xi.dtype, device=xi.device)
    T[..., :3, :3] = R
    T[..., :3, 3] = (V @ rho[..., None])[..., 0]
    T[..., 3, 3] = 1
    return T


def about_point(T: torch.Tensor, pivot: torch.Tensor) -> torch.Tensor:
    """The motion `T` (..., 4, 4), whose rotation turns about the origin, turned about `pivot` (3,) instead:
    C·T·C⁻¹ with C the translation to `pivot`. A pose increment applied on the left (world frame) rotates
    the sensor about the world origin; hundreds of metres from it, a small rotation then also moves the
    sensor by metres and the rotation and translation columns of a Jacobian are nearly collinear. About
    the sensor's own position they are not. Differentiable (autograd flows through it)."""
    pivot = pivot.to(T)
    out = T.clone()
    out[..., :3, 3] = T[..., :3, 3] + pivot - (T[..., :3, :3] @ pivot[..., None])[..., 0]
    return out


def so3_log(R: torch.Tensor) -> torch.Tensor:
    """(3, 3) rotation → rotation vector (3,), the inverse of `so3_exp` for angles below π."""
    cos = ((torch.trace(R) - 1) / 2).clamp(-1.0, 1.0)
    theta = torch.arccos(cos)
    v = torch.stack((R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]))
    if float(theta) < 1e-6:
        return v / 2
    return v * (theta / (2 * torch.sin(theta)))


def motion_size(a: torch.Tensor | np.ndarray, b: torch.Tensor | np.ndarray) -> tuple[float, float]:
    """(metres, radians) of the relative motion a⁻¹ · b between two (4, 4) poses: how far apart they are."""
    delta = (
        torch.linalg.inv(torch.as_tensor(a, dtype=torch.float64).cpu()) @ torch.as_tensor(b, dtype=torch.float64).cpu()
    )
    return float(delta[:3, 3].norm()), float(so3_log(delta[:3, :3]).norm())


def se3_log(T: torch.Tensor) -> torch.Tensor:
    """(4, 4) pose → twist (6,) = (ρ, ω), the inverse of `se3_exp`: scaling a twist and mapping it back
    moves along the same screw motion, which is what repeating a fraction or a multiple of the last
    frame's motion means (a vehicle that keeps turning at the same rate follows an arc, not a chord)."""
    w = so3_log(T[:3, :3])
    theta2 = (w * w).sum()
    K = so3_hat(w)
    eye = torch.eye(3, dtype=T.dtype, device=T.device)
    if float(theta2) < 1e-12:
        V_inv = eye - 0.5 * K
    else:
        theta = torch.sqrt(theta2)
        coef = (1 - theta * torch.sin(theta) / (2 * (1 - torch.cos(theta)))) / theta2
        V_inv = eye - 0.5 * K + coef * (K @ K)
    return torch.cat((V_inv @ T[:3, 3], w))


def scale_motion(T: torch.Tensor, factor: float) -> torch.Tensor:
    """`T` to the power `factor` (4, 4): the same screw motion, `factor` times as far."""
    return se3_exp(se3_log(T) * factor)
