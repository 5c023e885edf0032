"""Named starting points for `SimConfig`.

`tiny` exists for tests and smoke runs (a few seconds, one turn); `town` is the benchmark-sized sequence: a
loop around a block that ends by driving down the first street again, so loop closure and map reuse have
something to find.
"""

from __future__ import annotations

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
