"""Adam for one frame's optimisation: torch's fused Adam kernel, called without `torch.optim`.

The first step of a `torch.optim` optimiser in a process imports torch's compiler stack (`torch._dynamo`,
which `torch.optim` uses to keep its step out of graph capture): 1.1–1.7 s on two CPU cores, a fifth of
the wall time of a 25-scan `nfslam run`, paid by every run. The mapper needs nothing of what `torch.optim`
adds around the update (closures, state dicts, hooks, graph-capture guards): it builds a fresh optimiser
every frame over a few frame-local tensors and steps it a few dozen times.

`FrameAdam` keeps the same per-parameter state as `torch.optim.Adam(groups, fused=True)` — created at a
parameter's first gradient, so a level that joins late starts its own step count then — and calls the
same kernel with the same arguments and defaults, so the update is bit-identical to it
(`tests/test_frame_adam.py` compares the two).
"""

from __future__ import annotations

from collections.abc import Iterable

import torch

BETAS = (0.9, 0.999)  # torch.optim.Adam's defaults
EPS = 1e-8


class FrameAdam:
    """Adam without weight decay or AMSGrad over parameter groups (`{"params": [...], "lr": float}`)."""

    def __init__(self, groups: Iterable[dict]) -> None:
        self.groups = [(list(g["params"]), float(g["lr"])) for g in groups]
        # Per parameter: (first moment, second moment, step count as a float32 scalar on its device).
        self.state: dict[torch.Tensor, tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = {}

    def _state_of(self, p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        if p not in self.state:
            step = torch.zeros((), dtype=torch.float32, device=p.device)
            self.state[p] = (torch.zeros_like(p), torch.zeros_like(p), step)
        return self.state[p]

    @torch.no_grad()
    def step(self) -> None:
        """One update of every parameter that has a gradient; the others keep their values and state."""
        for params, lr in self.groups:
            live = [p for p in params if p.grad is not None]
            if not live:
                continue
            states = [self._state_of(p) for p in live]
            steps = [s[2] for s in states]
            torch._foreach_add_(steps, 1)
            torch._fused_adam_(
                live,
                [p.grad for p in live],
                [s[0] for s in states],
                [s[1] for s in states],
                [],
                steps,
                amsgrad=False,
                lr=lr,
                beta1=BETAS[0],
                beta2=BETAS[1],
                weight_decay=0.0,
                eps=EPS,
                maximize=False,
                grad_scale=None,
                found_inf=None,
            )

    def zero_grad(self) -> None:
        """Drop every gradient (as `zero_grad(set_to_none=True)`)."""
        for params, _ in self.groups:
            for p in params:
                p.grad = None
