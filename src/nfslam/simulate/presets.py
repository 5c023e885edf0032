"""Named starting points for `SimConfig`, and a preset with a user's changes (`configure`).

`tiny` exists for tests and smoke runs (a few seconds, one turn); `town` is the benchmark-sized sequence: a
loop around a block that ends by driving down the first street again, so loop closure and map reuse have
something to find.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from nfslam.errors import InputError
from nfslam.simulate.config import SimConfig

TINY = SimConfig(
    preset="tiny",
    frames=40,
    streets_x=(0.0, 40.0),
    streets_y=(0.0, 36.0),
    route=((20.0, 0.0), (40.0, 0.0), (40.0, 36.0)),
    turn_radius_m=7.0,
    margin_m=25.0,
    azimuth_steps=512,
    gt_cloud_density=50.0,
    gt_cloud_max_points=300_000,
)

TOWN = SimConfig(
    preset="town",
    frames=None,
    streets_x=(0.0, 80.0, 160.0),
    streets_y=(0.0, 64.0),
    # East along the first street, north, west, south through the middle, then west again down the first
    # street's first half: a loop around the eastern block plus a revisit of the start.
    route=((4.0, 0.0), (160.0, 0.0), (160.0, 64.0), (80.0, 64.0), (80.0, 0.0), (0.0, 0.0)),
    margin_m=40.0,
    azimuth_steps=1024,
    gt_cloud_density=100.0,
    gt_cloud_max_points=3_000_000,  # ~27,000 m² observed: room for the full 100/m²
)

PRESETS: dict[str, SimConfig] = {"tiny": TINY, "town": TOWN}

# The keys that shape the street-grid route, with the option that sets each (a trajectory file has none).
ROUTE_KEYS = {
    "speed_mps": "--speed",
    "turn_speed_mps": "--turn-speed",
    "turn_radius_m": "--turn-radius",
    "start_speed_mps": "--start-speed",
    "grade": "--grade",
}


def configure(preset: str, overrides: dict[str, Any], frames: str | None = None) -> SimConfig:
    """Preset `preset` with the `overrides` that are not None (`SimConfig` keys) and the `--frames` count
    or cut; an InputError for an unknown preset, a bad cut, or route keys given with a trajectory file.

    With a trajectory file and no `frames`, the whole file is driven rather than the preset's count."""
    if preset not in PRESETS:
        raise InputError(None, f"unknown preset '{preset}' (choose from {', '.join(PRESETS)})")
    given = {k: v for k, v in overrides.items() if v is not None}
    trajectory = given.get("trajectory")
    route = [flag for key, flag in ROUTE_KEYS.items() if key in given]
    if trajectory is not None and route:
        problem = f"{', '.join(route)} shape the street-grid route; a trajectory file is driven as it is"
        raise InputError(trajectory, problem)
    config = dataclasses.replace(PRESETS[preset], **given)
    cut = parse_cut(frames)
    if cut is not None:
        return dataclasses.replace(config, first_frame=cut[0], frames=cut[1])
    if trajectory is not None:
        return dataclasses.replace(config, frames=None)  # the whole file, not the preset's count
    return config


def parse_cut(text: str | None) -> tuple[int, int | None] | None:
    """`--frames` as (first frame, count): 'N' -> (0, N), 'A:B' -> (A, B - A), 'A:' -> (A, None: to the
    end), ':B' -> (0, B); None when not given."""
    if text is None:
        return None
    value = text.strip()
    try:
        if ":" not in value:
            return 0, int(value)
        a, b = (part.strip() for part in value.split(":", 1))
        first = int(a) if a else 0
        last = int(b) if b else None
    except ValueError:
        raise InputError(None, f"--frames must be a count N or a cut A:B of frame indices (got '{text}')") from None
    if first < 0 or (last is not None and last <= first):
        raise InputError(None, f"--frames {text}: a cut A:B needs 0 <= A < B")
    return first, None if last is None else last - first
