"""An analytic ground height field.

The ground is a closed-form sum of plane waves so that the mesh builder (which triangulates it) and the
trajectory (which puts wheels on it to get pitch and roll) agree exactly without sharing a grid, and so that
heights anywhere are one vectorised call. An optional linear term (a road grade) tilts the whole field, so
ground, buildings, street furniture and the wheels all sit on the same slope.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Protocol

import numpy as np


class HeightField(Protocol):
    """What the scene builders and the wheels need of a ground: its height anywhere, vectorised."""

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class Terrain:
    """h(x, y) = sum_k a_k sin(kx_k x + ky_k y + phase_k) + gx x + gy y + g0."""

    amplitudes: np.ndarray
    wave_vectors: np.ndarray  # K×2, rad/m
    phases: np.ndarray
    # (gx, gy, g0): the linear part; all zero (the default) adds nothing, not even rounding.
    linear: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @classmethod
    def random(cls, rng: np.random.Generator, relief_m: float, bumps_m: float) -> Terrain:
        """Long waves (60-250 m) give the slope that makes the trajectory 6-DoF; short ones (4-12 m) give
        the few-centimetre unevenness of a real road surface."""
        n_long, n_short = 4, 6
        lengths = np.concatenate([rng.uniform(60.0, 250.0, n_long), rng.uniform(4.0, 12.0, n_short)])
        heading = rng.uniform(0.0, 2.0 * np.pi, n_long + n_short)
        wave = (2.0 * np.pi / lengths)[:, None] * np.stack([np.cos(heading), np.sin(heading)], 1)
        # Peak-to-peak of a sum of K sines of amplitude a is at most 2Ka; sqrt(K) is the typical spread.
        amp_long = rng.uniform(0.5, 1.0, n_long) * relief_m / (2.0 * np.sqrt(n_long))
        amp_short = rng.uniform(0.5, 1.0, n_short) * bumps_m / (2.0 * np.sqrt(n_short))
        phases = rng.uniform(0.0, 2.0 * np.pi, n_long + n_short)
        return cls(np.concatenate([amp_long, amp_short]), wave, phases)

    def with_grade(self, origin: np.ndarray, direction: np.ndarray, grade: float) -> Terrain:
        """The same relief rising by `grade` metres per metre along `direction` (xy), zero at `origin`."""
        d = np.asarray(direction, float) / np.linalg.norm(direction)
        gx, gy = grade * d
        return dataclasses.replace(self, linear=(float(gx), float(gy), float(-(gx * origin[0] + gy * origin[1]))))

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        x, y = np.asarray(x, float), np.asarray(y, float)
        arg = x[..., None] * self.wave_vectors[:, 0] + y[..., None] * self.wave_vectors[:, 1] + self.phases
        h = np.sin(arg) @ self.amplitudes
        if self.linear != (0.0, 0.0, 0.0):
            gx, gy, g0 = self.linear
            h = h + (gx * x + gy * y + g0)
        return h
