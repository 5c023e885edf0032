"""FrameAdam is torch.optim.Adam(fused=True), bit for bit, without importing torch's compiler stack."""

from __future__ import annotations

import subprocess
import sys

import torch

from nfslam.mapping.frame_adam import FrameAdam


def _problem(seed: int) -> tuple[list[torch.Tensor], torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    params = [torch.randn((3, 50), generator=g).requires_grad_(True), torch.randn(7, generator=g).requires_grad_(True)]
    return params, torch.randn(50, generator=g)


def _train(make, iters: int = 12) -> list[torch.Tensor]:
    """Steps on a loss where the second parameter joins only at iteration 5 (as a finer level does)."""
    params, target = _problem(0)
    adam = make([{"params": [params[0]], "lr": 0.01}, {"params": [params[1]], "lr": 0.003}])
    for it in range(iters):
        loss = ((params[0].sum(0) - target) ** 2).mean()
        if it >= 5:
            loss = loss + (params[1] ** 3).sum()
        loss.backward()
        adam.step()
        adam.zero_grad()
    return [p.detach() for p in params]


def test_frame_adam_matches_torch_fused_adam_bit_for_bit() -> None:
    ours = _train(FrameAdam)
    theirs = _train(lambda groups: torch.optim.Adam(groups, fused=True))
    start, _ = _problem(0)
    assert not torch.equal(ours[1], start[1].detach())  # the late parameter was trained
    for a, b in zip(ours, theirs, strict=True):
        assert torch.equal(a, b)


def test_mapping_a_scan_does_not_import_the_compiler_stack() -> None:
    code = (
        "import sys, numpy as np, torch\n"
        "from nfslam.field import NeuralField\n"
        "from nfslam.mapping import Mapper\n"
        "from nfslam.runconfig import MappingOptions\n"
        "field = NeuralField(0.4, levels=3)\n"
        "scan = np.random.default_rng(0).uniform(-10, 10, (2000, 3)).astype(np.float32)\n"
        "Mapper(field, MappingOptions(iters=4)).update(scan, np.eye(4))\n"
        "print('torch._dynamo' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "False"
