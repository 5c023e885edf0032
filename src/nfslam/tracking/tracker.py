"""Pose of a new scan from the field learned on the scans before it, coarse to fine.

The objective is the paper's "direct path": the scan's points, moved by the pose, should lie on the
field's zero level set, so the residual of point i is `sdf(T · p_i)` and the gradient reaches the pose
through the query positions. A robust kernel keeps moving objects and unmapped surfaces from pulling the
pose. Levels are activated coarse to fine (first the coarsest level alone, then each finer one joins),
which widens the basin of convergence exactly as the paper observes.

Two optimisers share the schedule, the residuals and the failure checks:
- `gn`: Gauss–Newton / Levenberg–Marquardt; the Jacobian of point i w.r.t. a left se(3) increment
  (ρ, ω) is `[g_i, q_i × g_i]` with `q_i = T p_i` and `g_i = ∇sdf(q_i)` by central differences
  (`tracking.gradient: central`, the default) or one autograd pass;
- `gd`: the paper's gradient descent (Adam) on the twist, its gradient Jᵀ W r from the same Jacobian
  (`central`) or through autograd (the `paper` preset, as the paper).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import torch

from nfslam.geometry.transforms import about_point, se3_exp, transform_points
from nfslam.geometry.voxel import voxel_keys
from nfslam.stageclock import StageClock
from nfslam.tracking.options import TrackingOptions


class SignedDistanceField(Protocol):
    """What the tracker reads of a field: its levels, where its tensors live, and its voxel edges."""

    num_levels: int
    device: torch.device
    voxel_sizes: list[float]  # m, coarse → fine

    def sdf(self, points: torch.Tensor, levels: int | None = None) -> tuple[torch.Tensor, torch.Tensor]: ...


DEGENERATE = "degenerate"  # the flag of a scan that does not constrain every direction of its pose


@dataclass
class TrackResult:
    pose: torch.Tensor  # (4, 4) float64 T_world_lidar
    iterations: int
    valid_ratio: float
    residual: float  # final robust mean residual (m)
    initial_residual: float
    flags: str  # "" when tracking succeeded; else why it fell back to the prediction
    fit: float = float("nan")  # the scan's fit cost at `pose` (`Tracker.fit_costs`), where the odometry took it
    searched: bool = False  # the pose came from the pose search (tracking/search.py), not the prediction


def robust_weights(r: torch.Tensor, kernel: str, scale: float) -> torch.Tensor:
    """IRLS weights of the robust kernel for residuals `r`."""
    if kernel == "geman-mcclure":
        return (scale**2 / (scale**2 + r * r)) ** 2
    if kernel == "huber":
        a = r.abs()
        return torch.where(a <= scale, torch.ones_like(a), scale / a.clamp_min(1e-12))
    return torch.ones_like(r)


class Tracker:
    def __init__(self, field: SignedDistanceField, options: TrackingOptions) -> None:
        self.field = field
        self.options = options
        self.schedule = self._level_schedule(options.schedule, field.num_levels)
        self.levels_all = self.schedule[-1][0] if self.schedule else field.num_levels  # the last stage's levels
        # ms per stage; the odometry hands in a fresh clock for each scan and reads it afterwards
        self.clock = StageClock(field.device)

    @staticmethod
    def _level_schedule(schedule: list[int], num_levels: int) -> list[tuple[int, int]]:
        """[(levels active, iterations), ...]; a schedule longer than the field's levels ends at all levels."""
        return [(min(i + 1, num_levels), n) for i, n in enumerate(schedule) if n > 0]

    def _residuals(self, points: torch.Tensor, pose: torch.Tensor, levels: int):
        q = transform_points(pose, points)
        sdf, valid = self.field.sdf(q, levels=levels)
        return q, sdf, valid

    def _gradient(self, q: torch.Tensor, levels: int) -> tuple[torch.Tensor, torch.Tensor]:
        """∇sdf (Q, 3) at world points `q` and where it is defined (Q,): by central differences over
        `gradient_step` metres, which sees the slope of a field whose value varies mostly from voxel to
        voxel (the concatenated-corner MLPs learn such fields) where autograd sees a flat voxel inside,
        or by autograd."""
        o = self.options
        if o.gradient == "autograd":
            with torch.enable_grad():
                q = q.detach().requires_grad_(True)
                sdf, valid = self.field.sdf(q, levels=levels)
                (grad,) = torch.autograd.grad(sdf.sum(), q)
            return grad, valid
        with torch.no_grad():
            h = o.gradient_step
            offsets = torch.eye(3, dtype=q.dtype, device=q.device) * h
            probe = torch.cat((q[None] + offsets[:, None], q[None] - offsets[:, None])).reshape(-1, 3)
            s, v = self.field.sdf(probe, levels=levels)
            s, v = s.reshape(2, 3, -1), v.reshape(2, 3, -1)
            return ((s[0] - s[1]) / (2 * h)).T, v.all(dim=(0, 1))

    def _robust_mean_of(self, evaluated: tuple) -> tuple[float, float]:
        """(robust mean |residual| of the points used, fraction of points inside the field) of an
        evaluation (q, sdf, valid) already made."""
        _, sdf, valid = evaluated
        o = self.options
        use = valid & (sdf.abs() < o.max_residual)
        if not use.any():
            return float("inf"), 0.0
        r = sdf[use]
        w = robust_weights(r, o.robust_kernel, o.kernel_scale)
        return float((w * r.abs()).sum() / w.sum()), float(valid.float().mean())

    def track(self, points: torch.Tensor, initial: torch.Tensor) -> TrackResult:
        """Optimise the pose of `points` (N, 3, LiDAR frame) starting from `initial` (4×4); the result
        carries the scan's fit cost at the pose it returns (`fit_costs`), from the evaluation that checked
        it, so no evaluation of the start or the end pose is made twice."""
        o = self.options
        device = self.field.device
        points = points.to(device, torch.float32)
        initial = initial.to(device, torch.float64)
        points = self.spatial_order(points, initial)
        self.clock.lap("order")
        levels_all = self.levels_all
        with torch.no_grad():
            at_start = self._residuals(points, initial, levels_all)
            start_residual, start_valid = self._robust_mean_of(at_start)
            # Enough points must lie where the first stage looks (its coarse levels, whose voxels are larger
            # and reach farther off the surfaces than the finest); the end result is checked at the finest.
            first_levels = self.schedule[0][0] if self.schedule else levels_all
            first = at_start
            if first_levels != levels_all:
                first = self._residuals(points, initial, first_levels)
                _, start_valid = self._robust_mean_of(first)
        self.clock.lap("check")
        if start_valid < o.min_valid_ratio:
            fit = self._fit_of(at_start)
            return TrackResult(initial, 0, start_valid, start_residual, start_residual, "few-valid", fit)
        if o.optimizer == "gn":
            pose, iterations, flags, at_end = self.gauss_newton(points, initial, first)
            pose, iterations, flags, at_end = self._fine_from_start(
                points, initial, at_start, (pose, iterations, flags, at_end)
            )
        else:
            pose, iterations, flags = self._gradient_descent(points, initial)
            at_end = None
        with torch.no_grad():
            at_end = at_end if at_end is not None else self._residuals(points, pose, levels_all)
            residual, valid = self._robust_mean_of(at_end)
        self.clock.lap("check")
        correction = float(torch.linalg.norm(pose[:3, 3] - initial[:3, 3]))
        if flags in ("", DEGENERATE):
            if valid < o.min_valid_ratio:
                flags = "few-valid"
            elif correction > o.max_correction:
                flags = "diverged"
            elif residual > o.max_residual_growth * start_residual:
                flags = "residual-growth"
        if flags not in ("", DEGENERATE):
            return TrackResult(initial, iterations, valid, residual, start_residual, flags, self._fit_of(at_start))
        # a degenerate scan keeps the start pose only along the directions it does not constrain
        return TrackResult(pose, iterations, valid, residual, start_residual, flags, self._fit_of(at_end))

    def _fine_from_start(self, points: torch.Tensor, initial: torch.Tensor, at_start: tuple, coarse: tuple) -> tuple:
        """The schedule's result `coarse` = (pose, iterations, flag, evaluation at the pose), or, where that
        pose fits the map clearly worse than the start did (`retrack_ratio`), the last stage alone from the
        start, whichever fits best.

        Why: the coarse levels' own minimum can lie off the pose (on the simulated town, `synthetic`
        preset, the coarsest 0.4 m level pulled a scan 16-25 cm down from a prediction 5 cm off, and the
        last stage, whose 0.1 m kernel treats ground residuals of 16 cm as outliers, could not bring it
        back: the run lost its height there). The last stage's cost is the fit cost itself, so it only goes
        downhill from the start: the returned pose never fits clearly worse than the prediction. A good frame
        pays one comparison; a retried one the last stage's iterations."""
        pose, iterations, flags, at_end = coarse
        if len(self.schedule) < 2 or at_end is None or flags not in ("", DEGENERATE):
            return coarse
        end_fit = self._fit_of(at_end)
        if end_fit <= self._fit_of(at_start) * self.options.retrack_ratio:
            return coarse
        r_pose, r_iterations, r_flags, r_end = self.gauss_newton(
            points, initial, at_start, first_stage=len(self.schedule) - 1
        )
        if r_flags not in ("", DEGENERATE) or r_end is None or self._fit_of(r_end) >= end_fit:
            return pose, iterations + r_iterations, flags, at_end
        return r_pose, iterations + r_iterations, r_flags, r_end

    def _fit_of(self, evaluated: tuple) -> float:
        """`fit_costs` of an evaluation (q, sdf, valid) with all levels, at the final kernel scale."""
        _, sdf, valid = evaluated
        return float(self._bounded_cost(sdf, valid, self.options.kernel_scale).mean())

    def spatial_order(self, points: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
        """The points sorted by the key of the finest voxel they fall in at `pose`, the order of the grid's
        sorted keys. Every field evaluation binary-searches those keys; queries in key order reuse the
        cache lines of the previous search, and they stay nearly in order as the pose moves by centimetres:
        about 10 % less tracking time per KITTI scan (eval/bench_tracking_speed.py). The poses change by
        1e-14 m (the Gauss-Newton sums run in another order)."""
        cell = self.field.voxel_sizes[-1]
        keys, _ = voxel_keys(transform_points(pose, points), cell)
        return points[torch.argsort(keys)]

    def stage_scale(self, stage: int) -> float:
        """Robust-kernel scale of schedule stage `stage`: from `kernel_scale_coarse` at the first stage down
        to `kernel_scale` at the last, geometrically (a wide basin first, outlier rejection at the end)."""
        o = self.options
        n = len(self.schedule)
        if n <= 1 or o.kernel_scale_coarse <= 0:
            return o.kernel_scale
        f = stage / (n - 1)
        return float(o.kernel_scale_coarse ** (1 - f) * o.kernel_scale**f)

    def _robust_cost(self, points: torch.Tensor, pose: torch.Tensor, levels: int, scale: float) -> tuple[float, tuple]:
        """Mean bounded robust cost over ALL points: unmapped or far points cost the kernel's maximum (1),
        so costs of two poses are comparable even where their valid sets differ; and the (q, sdf, valid)
        it was computed from, which the next linearisation reuses."""
        with torch.no_grad():
            q, sdf, valid = self._residuals(points, pose, levels)
        return float(self._bounded_cost(sdf, valid, scale).mean()), (q, sdf, valid)

    def _bounded_cost(self, sdf: torch.Tensor, valid: torch.Tensor, scale: float) -> torch.Tensor:
        """Per point r²/(k² + r²), and the maximum 1 where the point is off the map or beyond
        `max_residual`: the one cost that the optimiser's steps and the fit check both use."""
        r2 = sdf.double() ** 2
        inside = valid & (sdf.abs() < self.options.max_residual)
        return torch.where(inside, r2 / (scale**2 + r2), torch.ones_like(r2))

    def fit_costs(
        self, points: torch.Tensor, poses: torch.Tensor, levels: int | None = None, scale: float | None = None
    ) -> torch.Tensor:
        """(H,) the bounded robust cost of the scan `points` at each of `poses` (H, 4, 4), in one field
        evaluation: the mean over ALL points of r²/(k² + r²), where a point outside the map or farther than
        `max_residual` costs the maximum, 1. Unlike the tracker's residual over the points it used, this
        does not improve when points fall off the map, so it ranks guesses far outside the Gauss–Newton
        basin (where the truncated field is flat and gives no gradient) and says how well a scan fits."""
        o = self.options
        levels = self.levels_all if levels is None else levels
        k = o.kernel_scale if scale is None else scale
        poses = poses.to(points.device, torch.float64)
        R = poses[:, :3, :3].to(points.dtype)
        t = poses[:, :3, 3].to(points.dtype)
        q = (points[None] @ R.transpose(1, 2) + t[:, None]).reshape(-1, 3)
        with torch.no_grad():
            sdf, valid = self.field.sdf(q, levels=levels)
        return self._bounded_cost(sdf, valid, k).reshape(poses.shape[0], -1).mean(dim=1)

    def gauss_newton(
        self, points: torch.Tensor, pose: torch.Tensor, first: tuple | None = None, first_stage: int = 0
    ) -> tuple[torch.Tensor, int, str, tuple | None]:
        """Levenberg–Marquardt: a step that raises the robust cost is refused and the damping raised;
        steps are clamped to a trust region so that one bad linearisation cannot throw the pose off the map.

        What an iteration costs is field evaluations, so none is repeated: a refused step keeps the
        linearisation (the pose did not move) and only re-solves with more damping, and `max_refusals`
        refusals in a row end the stage; an accepted step's residuals are the next linearisation's. An
        accepted step costs seven evaluations per point (the residual and six for the gradient), a refused
        one a single evaluation; `first` is the evaluation (q, sdf, valid) at `pose` with the levels of
        stage `first_stage` (where the run begins; earlier stages are skipped) where the caller made it.
        Returns the pose, the iterations, the flag, and the evaluation at the returned pose with all levels
        where the last stage had them (None if not). (Keeping the gradient
        over several accepted steps, in the world frame, until the points had moved 5 cm saved a third of the
        tracking time but doubled the ATE on KITTI 00 0–24 and quadrupled it on the simulated tiny
        sequence: the gradient is re-taken at every step.)"""
        o = self.options
        iterations, degenerate = 0, False
        for stage, (levels, n) in enumerate(self.schedule):
            if stage < first_stage:
                continue
            lam = o.damping
            scale = self.stage_scale(stage)
            if stage == first_stage and first is not None:
                cost, centre = float(self._bounded_cost(first[1], first[2], scale).mean()), first
            else:
                cost, centre = self._robust_cost(points, pose, levels, scale)
            system, refusals = None, 0
            for _ in range(n):
                iterations += 1
                if system is None:
                    pivot = pose[:3, 3].clone()  # the twist turns about the sensor, not the world origin
                    system = self._linearise(centre, self._gradient(centre[0], levels), scale, pivot)
                    if isinstance(system, str):
                        return pose, iterations, system, None
                    degenerate |= system[3] is not None
                with torch.no_grad():
                    delta = self._solve(system, lam)
                    # trust region: at most max_step_translation metres and max_step_rotation radians
                    t_norm, r_norm = float(delta[:3].norm()), float(delta[3:].norm())
                    shrink = min(
                        1.0, o.max_step_translation / max(t_norm, 1e-12), o.max_step_rotation / max(r_norm, 1e-12)
                    )
                    delta = delta * shrink
                    candidate = about_point(se3_exp(delta), pivot) @ pose
                new_cost, evaluated = self._robust_cost(points, candidate, levels, scale)
                if new_cost <= cost:
                    gain = cost - new_cost
                    pose, cost, centre, system, refusals = candidate, new_cost, evaluated, None, 0
                    lam = max(lam / 3.0, 1e-7)
                    # a stage ends when the step is tiny or no longer pays (the coarse levels' own
                    # minimum is not the pose: creeping towards it is time better spent on finer ones)
                    if float(delta.abs().max()) < o.converged_step or gain < o.converged_gain * cost:
                        break
                else:
                    lam = min(lam * 4.0, 1e4)
                    refusals += 1
                    if refusals >= o.max_refusals:
                        break
            self.clock.lap(f"levels{levels}")
        at_end = centre if self.schedule and self.schedule[-1][0] == self.levels_all else None
        return pose, iterations, DEGENERATE if degenerate else "", at_end

    @staticmethod
    def _solve(system: tuple, lam: float) -> torch.Tensor:
        """The damped Gauss–Newton step (6,) of `system` = (H, b, diag, basis). With a `basis` (the
        normalised Hessian's well-conditioned eigenvectors, 6×k) the step is solved in their span only and
        is zero along the directions the scan does not constrain (a corridor's length, a plain's x, y and
        yaw), which keep the starting pose instead of noise; the constrained ones are still corrected."""
        H, b, diag, basis = system
        if basis is None:
            return -torch.linalg.solve(H + lam * torch.diag(diag), b)
        d = torch.sqrt(diag)
        Hn = H / (d[:, None] * d[None, :])
        reduced = basis.T @ Hn @ basis + lam * torch.eye(basis.shape[1], dtype=H.dtype, device=H.device)
        return (basis @ -torch.linalg.solve(reduced, basis.T @ (b / d))) / d

    def _linearise(self, centre: tuple, gradient: tuple, scale: float, pivot: torch.Tensor):
        """(H, b, diag, basis) of the weighted Gauss–Newton system from the residuals `centre` = (q, sdf,
        valid) and the field gradient `gradient` = (∇sdf, valid) there, or the failure flag; `basis` is
        None, or where the normalised Hessian has eigenvalues below `min_hessian_eig` (a degenerate scan)
        the eigenvectors of the others, to which `_solve` confines the step. The twist's rotation
        turns about `pivot` (the sensor's position, see `about_point`): about the world origin the
        normalised Hessian of a well-constrained scan 270 m away from it had an eigenvalue below
        `min_hessian_eig`, and every frame beyond was flagged degenerate and left at the prediction."""
        o = self.options
        q, sdf, valid = centre
        grad, grad_valid = gradient
        with torch.no_grad():
            use = valid & grad_valid & (sdf.abs() < o.max_residual)
            if int(use.sum()) < 6:
                return "few-valid"
            r = sdf[use].double()
            g = grad[use].double()
            qq = q[use].double() - pivot.to(q.device, torch.float64)
            J = torch.cat((g, torch.cross(qq, g, dim=1)), dim=1)  # (M, 6)
            w = robust_weights(r, o.robust_kernel, scale)
            H = (J * w[:, None]).T @ J
            b = (J * w[:, None]).T @ r
            diag = torch.diagonal(H).clamp_min(1e-12)
            Hn = H / torch.sqrt(diag[:, None] * diag[None, :])
            eigenvalues, vectors = torch.linalg.eigh(Hn)
            good = eigenvalues >= o.min_hessian_eig
            if not bool(good.any()):
                return DEGENERATE
            basis = None if bool(good.all()) else vectors[:, good]
        return H, b, diag, basis

    def _gradient_descent(self, points: torch.Tensor, pose: torch.Tensor) -> tuple[torch.Tensor, int, str]:
        o = self.options
        # Translation and rotation as separate parameters: Adam's step is ~lr per coordinate, and 0.01 m is
        # a sensible step where 0.01 rad (0.57°, 0.3 m at 30 m range) is not.
        xt = torch.zeros(3, dtype=torch.float64, device=pose.device, requires_grad=True)
        xr = torch.zeros(3, dtype=torch.float64, device=pose.device, requires_grad=True)
        optimiser = torch.optim.Adam([{"params": [xt], "lr": o.lr}, {"params": [xr], "lr": o.lr_rotation}])
        base = pose
        pivot = base[:3, 3].clone()  # the twist turns about the sensor (see `about_point`)
        iterations = 0
        for stage, (levels, n) in enumerate(self.schedule):
            scale = self.stage_scale(stage)
            for _ in range(n):
                iterations += 1
                current = about_point(se3_exp(torch.cat((xt, xr))), pivot) @ base
                optimiser.zero_grad()
                if o.gradient == "central":
                    flag = self._twist_gradient(points, current.detach(), levels, scale, (xt, xr), pivot)
                    if flag:
                        # gd has no confined step: a degenerate scan keeps the start pose whole
                        return (base if flag == DEGENERATE else current.detach()), iterations, flag
                else:
                    q = points @ current[:3, :3].T.float() + current[:3, 3].float()
                    sdf, valid = self.field.sdf(q, levels=levels)
                    use = valid & (sdf.detach().abs() < o.max_residual)
                    if int(use.sum()) < 6:
                        return current.detach(), iterations, "few-valid"
                    r = sdf[use]
                    w = robust_weights(r.detach(), o.robust_kernel, scale)
                    loss = (w * r * r).sum() / w.sum()
                    loss.backward()
                optimiser.step()
        return (about_point(se3_exp(torch.cat((xt, xr))), pivot) @ base).detach(), iterations, ""

    def _twist_gradient(
        self,
        points: torch.Tensor,
        pose: torch.Tensor,
        levels: int,
        scale: float,
        twist: tuple[torch.Tensor, torch.Tensor],
        pivot: torch.Tensor,
    ) -> str:
        """Set the gradient of the robust loss with respect to the twist (xt, xr) from the field gradient by
        central differences (the Jacobian Gauss–Newton uses: Jᵀ W r), not through autograd, whose
        within-voxel slope left gradient descent stalled 20-60 cm off from 0.5 m + 2°; Adam's step does
        not depend on the gradient's scale, so the loss's normalisation is left out. Returns a failure
        flag, or "". The twist (xt, xr) turns about `pivot`."""
        with torch.no_grad():
            centre = self._residuals(points, pose, levels)
        system = self._linearise(centre, self._gradient(centre[0], levels), scale, pivot)
        if isinstance(system, str):
            return system
        if system[3] is not None:
            return DEGENERATE
        b = system[1]
        xt, xr = twist
        xt.grad, xr.grad = b[:3].clone(), b[3:].clone()
        return ""
