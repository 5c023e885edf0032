"""Marching cubes over the field's allocated voxels only, chunk by chunk, into an Open3D triangle mesh.

Space is cut into cubic blocks of `block` mesh cells; only blocks that overlap allocated finest-level
voxels are visited, each is sampled on the global lattice `resolution · Z³` (so neighbouring blocks
share their boundary samples and their boundary vertices coincide exactly), and a cell is kept only when
all 8 of its samples lie in allocated voxels: no surface is invented in unmapped space. Memory is bounded
by `batch_points` field queries at a time whatever the map's size.

Samples must lie in allocated voxels, and a cell is meshed only when its centre lies in a voxel that held
a measurement (the allocation's dilation band gives the field values on both sides of the surface, but
the surface itself is only trusted where it was observed, as SHINE-Mapping's octree mask).

`levels=1` meshes the coarsest level's prediction alone over the same region (the paper's Fig. 4a);
`color_by_level` colours the full mesh by how far the coarse level alone is from it (what the finer
levels add). `label_mesh` colours a mesh by the class the field's semantic head predicts at its vertices
(SemanticKITTI's colour map, the paper's Fig. 1) and returns those classes, which a run directory keeps
beside mesh.ply as `mesh_labels.npy` (one uint8 training class per vertex, in the PLY's vertex order).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import open3d as o3d
import torch
from skimage import measure

from nfslam.field import NeuralField
from nfslam.field.grid import SparseGrid
from nfslam.geometry.voxel import cube_offsets, decode_keys, encode_keys, merge_sorted, sorted_lookup, voxel_keys


def _blocks(field: NeuralField, block_m: float, level: int, allocated: bool) -> torch.Tensor:
    """(B, 3) integer coordinates of the blocks (edge `block_m`) that overlap observed (or allocated)
    voxels of `level`."""
    grid = field.grids[level]
    size = grid.voxel_size
    use_observed = grid.observed.numel() and not allocated
    coords = decode_keys(grid.observed) if use_observed else grid.voxel_coords()  # (V, 3)
    keys = []
    for start in range(0, coords.shape[0], 1 << 20):
        c = coords[start : start + (1 << 20)]
        corners = (c[:, None, :] + grid.offsets[None]).double() * size  # (n, 8, 3) voxel corner positions
        keys.append(torch.unique(encode_keys(torch.floor(corners / block_m).long())))
    if not keys:
        return torch.zeros((0, 3), dtype=torch.long)
    return decode_keys(torch.unique(torch.cat(keys)))


def extract_mesh(
    field: NeuralField,
    resolution: float | None = None,
    levels: int | None = None,
    block: int = 32,
    batch_points: int = 1 << 20,
    color_by_level: bool = False,
    mask_level: int = -1,
    mask: str = "observed",
    grow: int = 0,
    grow_along: str = "surface",
    plane_tolerance: float = 0.3,
    plane_angle: float = 37.0,
) -> o3d.geometry.TriangleMesh:
    """The zero level set of `field` (with the `levels` coarsest levels; None: all) as a triangle mesh,
    sampled every `resolution` metres (default: the finest level's edge).

    Cells are meshed where level `mask_level` (default: the finest) observed a measurement
    (`mask="observed"`), or anywhere it is allocated (`mask="allocated"`: the observed voxels and their
    dilation band). The finest level gives the most faithful surface; a coarser level or the allocated
    band fills gaps between sparse far scan lines, where the surface is interpolated rather than measured.
    `grow` > 0 widens the observed mask by that many voxels of level `mask_level` in every direction
    (`grow_along="cube"`: the cube around each observed voxel): far scan lines leave strips one voxel wide,
    and the surface between neighbouring strips is trustworthy only where the field was trained on both
    sides of it. The default, `grow_along="surface"`, grows only into the voxels that the tangent plane of
    an observed voxel's own surface passes through, and keeps a triangle there only when it continues that
    plane: its centroid within `plane_tolerance` voxel edges of it, its normal within `plane_angle` degrees
    of the plane's (on a 150-frame town: F 88.8 % with the cube, 91.0 % along the surface).
    """
    if mask not in ("observed", "allocated"):
        raise ValueError(f"mask must be 'observed' or 'allocated', not {mask!r}")
    res = float(resolution or field.resolution)
    if res <= 0:
        raise ValueError("mesh resolution must be > 0")
    if not -field.num_levels <= mask_level < field.num_levels:
        raise ValueError(f"mask_level must be a level index in 0..{field.num_levels - 1} (or negative)")
    if grow < 0:
        raise ValueError("mask growth must be >= 0 voxels")
    if grow_along not in ("cube", "surface"):
        raise ValueError(f"grow_along must be 'cube' or 'surface', not {grow_along!r}")
    level = mask_level % field.num_levels
    grid = field.grids[level]
    block = max(int(block), math.ceil(field.voxel_sizes[level] / res))
    blocks = _blocks(field, block * res, level, mask == "allocated" or grow > 0).to(field.device)
    seeds = grid.observed if grid.observed.numel() else grid.keys
    plane_keys = planes = None
    if not grow:
        grown = None
    elif grow_along == "surface":
        plane_keys, planes = _tangent_planes(field, level, seeds, grow, levels)
        grown = merge_sorted(seeds, None, plane_keys, None)[0]  # both sorted, and disjoint
    else:
        grown = _grown_keys(seeds, grow)
    n = block + 1
    ijk = torch.stack(torch.meshgrid(*(torch.arange(n, device=field.device),) * 3, indexing="ij"), dim=-1).reshape(
        -1, 3
    )
    cell_ijk = ijk.view(n, n, n, 3)[:-1, :-1, :-1].reshape(-1, 3)
    per_group = max(1, batch_points // (n**3))
    vertices: list[np.ndarray] = []
    faces: list[np.ndarray] = []
    count = 0
    for start in range(0, blocks.shape[0], per_group):
        group = blocks[start : start + per_group]
        lattice = group[:, None, :] * block + ijk[None]  # (G, n³, 3) integer lattice coordinates
        points = (lattice.reshape(-1, 3).double() * res).float()
        valid = field.contains(points, 0)
        sdf = torch.ones(points.shape[0], device=field.device)
        if valid.any():
            sdf[valid] = field.sdf_batched(points[valid], levels)
        centres = ((group[:, None, :] * block + cell_ijk[None]).reshape(-1, 3).double() + 0.5) * res
        if grown is not None:
            observed = grid.in_keys(grown, centres.float())
        elif mask == "observed":
            observed = grid.observed_contains(centres.float())
        else:
            observed = grid.contains(centres.float())
        sdf_np = sdf.view(-1, n, n, n).cpu().numpy().astype(np.float64)
        valid_np = valid.view(-1, n, n, n).cpu().numpy()
        observed_np = observed.view(-1, block, block, block).cpu().numpy()
        origins = (group * block).cpu().numpy()
        for b in range(group.shape[0]):
            verts, tris = _march(sdf_np[b], valid_np[b], observed_np[b])
            if len(tris):
                vertices.append(verts + origins[b])
                faces.append(tris + count)
                count += len(verts)
    if planes is not None and len(planes) and faces:  # no grown voxel: every kept cell is observed
        verts_all = np.concatenate(vertices) * res
        tris_all = np.concatenate(faces)
        tolerance, min_cos = plane_tolerance * grid.voxel_size, math.cos(math.radians(plane_angle))
        faces = [tris_all[_continuing(verts_all, tris_all, grid, seeds, plane_keys, planes, tolerance, min_cos)]]
    return _assemble(field, vertices, faces, res, color_by_level)


def _grown_keys(keys: torch.Tensor, grow: int) -> torch.Tensor:
    """Sorted keys of the voxels within `grow` voxels (cube) of `keys`, built once per mesh; chunked so
    that the (2g+1)³ shifted copies never all sit in memory at once."""
    shifts = cube_offsets(grow, keys.device)
    out = keys
    chunk = max(1, (1 << 24) // len(shifts))
    for start in range(0, keys.numel(), chunk):
        coords = decode_keys(keys[start : start + chunk])
        shifted = encode_keys((coords[:, None, :] + shifts[None]).reshape(-1, 3))
        out = torch.unique(torch.cat((out, shifted)))
    return out


def _tangent_planes(
    field: NeuralField, level: int, seeds: torch.Tensor, grow: int, levels: int | None
) -> tuple[torch.Tensor, torch.Tensor]:
    """The voxels within `grow` voxels of the observed `seeds` that the surface through a seed passes
    through, as that seed's own field sees it, with the plane itself: (sorted keys (K,) of such voxels that
    are not seeds, planes (K, 4) as unit normal and offset, n·x + d = 0, from the seed whose plane passes
    closest to the voxel's centre).

    The field is right within a few centimetres of a measured surface but can be wrong one voxel off it;
    growing only along the tangent plane fills the strips between scan lines without meshing those voxels.
    The centre's value and central differences (a quarter voxel either way) of the field being meshed
    (its `levels` coarsest levels) give the plane: 7 field queries per observed voxel, once per mesh."""
    size = field.grids[level].voxel_size
    device = seeds.device
    shifts = cube_offsets(grow, device)
    shifts = shifts[shifts.abs().sum(dim=1) > 0]
    offsets = shifts.T.float() * size  # (3, S)
    h = 0.25 * size
    steps = torch.cat((torch.eye(3, device=device), -torch.eye(3, device=device))) * h  # (6, 3)
    keys, planes, gaps = [seeds[:0]], [torch.zeros((0, 4), device=device)], [torch.zeros(0, device=device)]
    for start in range(0, seeds.numel(), 1 << 18):
        coords = decode_keys(seeds[start : start + (1 << 18)])
        centres = ((coords.double() + 0.5) * size).float()
        stencil = torch.cat((centres[None], centres[None] + steps[:, None]), dim=0)  # (7, n, 3)
        s = field.sdf_batched(stencil.reshape(-1, 3), levels).view(7, -1)
        grad = ((s[1:4] - s[4:7]) / (2 * h)).T  # (n, 3)
        norm = grad.norm(dim=1).clamp_min(1e-6)
        normal = grad / norm[:, None]
        dist = s[0] / norm  # the centre's distance to the plane
        gap = dist[:, None] + normal @ offsets  # (n, S): the plane's distance to each neighbour's centre
        reach = 0.5 * size * normal.abs().sum(dim=1, keepdim=True)  # a plane meets a cube within this
        seed_i, shift_i = (gap.abs() <= reach).nonzero(as_tuple=True)
        plane = torch.cat((normal, (dist - (normal * centres).sum(dim=1))[:, None]), dim=1)
        keys.append(encode_keys(coords[seed_i] + shifts[shift_i]))
        planes.append(plane[seed_i])
        gaps.append(gap[seed_i, shift_i].abs())
    key, plane, gap = torch.cat(keys), torch.cat(planes), torch.cat(gaps)
    _, is_seed = sorted_lookup(seeds, key)
    key, plane, gap = key[~is_seed], plane[~is_seed], gap[~is_seed]
    order = torch.argsort(gap, stable=True)
    order = order[torch.argsort(key[order], stable=True)]  # by key, the closest plane first
    key, plane = key[order], plane[order]
    first = torch.ones_like(key, dtype=torch.bool)
    first[1:] = key[1:] != key[:-1]
    return key[first], plane[first]


def _continuing(
    verts: np.ndarray,
    tris: np.ndarray,
    grid: SparseGrid,
    seeds: torch.Tensor,
    keys: torch.Tensor,
    planes: torch.Tensor,
    tolerance: float,
    min_cos: float,
) -> np.ndarray:
    """(T,) bool: the triangles in observed voxels, and those in grown voxels that lie on the voxel's tangent
    plane (centroid within `tolerance` m of it, normal within acos(`min_cos`) of its normal)."""
    keep = np.ones(len(tris), dtype=bool)
    for start in range(0, len(tris), 1 << 21):
        corners = torch.from_numpy(verts[tris[start : start + (1 << 21)]]).float().to(seeds.device)  # (t, 3, 3)
        centroid = corners.mean(dim=1)
        cell = voxel_keys(centroid, grid.voxel_size)[0]
        pos, grown = sorted_lookup(keys, cell)
        plane = planes[pos]
        normal = torch.linalg.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        cos = (normal * plane[:, :3]).sum(dim=1).abs() / normal.norm(dim=1).clamp_min(1e-12)
        on_plane = ((centroid * plane[:, :3]).sum(dim=1) + plane[:, 3]).abs() <= tolerance
        ok = sorted_lookup(seeds, cell)[1] | (grown & on_plane & (cos >= min_cos))
        keep[start : start + len(corners)] = ok.cpu().numpy()
    return keep


def _march(volume: np.ndarray, valid: np.ndarray, observed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Marching cubes on one block; triangles are kept in observed cells whose 8 samples are allocated."""
    cell_ok = observed & valid[:-1, :-1, :-1]
    for dx in (0, 1):
        for dy in (0, 1):
            for dz in (0, 1):
                cell_ok &= valid[dx : dx + cell_ok.shape[0], dy : dy + cell_ok.shape[1], dz : dz + cell_ok.shape[2]]
    if not cell_ok.any():
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    inside = volume[valid]
    if inside.min() > 0 or inside.max() < 0:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    try:
        verts, tris, _, _ = measure.marching_cubes(volume, level=0.0, gradient_direction="descent")
    except (RuntimeError, ValueError):  # no crossing at the iso value
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    # The cell a triangle lies in: the floor of its centroid (every triangle lies within one cell).
    cell = np.floor(verts[tris].mean(axis=1)).astype(np.int64)
    cell = np.clip(cell, 0, np.array(cell_ok.shape) - 1)
    keep = cell_ok[cell[:, 0], cell[:, 1], cell[:, 2]]
    return verts, tris[keep]


def _assemble(
    field: NeuralField, vertices: list[np.ndarray], faces: list[np.ndarray], res: float, color_by_level: bool
) -> o3d.geometry.TriangleMesh:
    mesh = o3d.geometry.TriangleMesh()
    if not faces:
        return mesh
    verts = np.concatenate(vertices) * res  # lattice units → metres (integers first: exact on seams)
    mesh.vertices = o3d.utility.Vector3dVector(verts)
    mesh.triangles = o3d.utility.Vector3iVector(np.concatenate(faces).astype(np.int32))
    mesh.remove_duplicated_vertices()
    mesh.remove_unreferenced_vertices()
    mesh.remove_degenerate_triangles()
    mesh.compute_vertex_normals()
    if color_by_level and field.num_levels > 1:
        pts = torch.from_numpy(np.asarray(mesh.vertices)).float().to(field.device)
        coarse = field.sdf_batched(pts, levels=1)
        full = field.sdf_batched(pts)
        detail = (coarse - full).abs().cpu().numpy()
        mesh.vertex_colors = o3d.utility.Vector3dVector(_colormap(detail / max(field.resolution, 1e-9)))
    return mesh


def _colormap(x: np.ndarray) -> np.ndarray:
    """0 → blue (the coarse level alone is right), 1 (one finest voxel) and above → red."""
    t = np.clip(x, 0.0, 1.0)[:, None]
    blue, white, red = np.array([0.2, 0.3, 0.9]), np.array([0.95, 0.95, 0.95]), np.array([0.85, 0.1, 0.1])
    low = blue + (white - blue) * np.clip(2 * t, 0, 1)
    return np.where(t < 0.5, low, white + (red - white) * np.clip(2 * t - 1, 0, 1))


MESH_LABELS = "mesh_labels.npy"


def label_mesh(field: NeuralField, mesh: o3d.geometry.TriangleMesh) -> np.ndarray:
    """(V,) uint8 predicted training class per vertex; colours the mesh's vertices by class in place."""
    from nfslam.semantics import class_colors

    if not field.has_semantics:
        raise ValueError("the field has no semantic head")
    verts = np.asarray(mesh.vertices)
    if len(verts) == 0:
        return np.zeros(0, np.uint8)
    pts = torch.from_numpy(verts).float().to(field.device)
    labels = field.classify(pts).cpu().numpy().astype(np.uint8)
    mesh.vertex_colors = o3d.utility.Vector3dVector(class_colors()[labels])
    return labels


def write_mesh(mesh: o3d.geometry.TriangleMesh, path: Path) -> None:
    """Write a PLY (or any suffix Open3D knows); raises OSError when Open3D cannot."""
    if not o3d.io.write_triangle_mesh(str(path), mesh):
        raise OSError(f"Open3D could not write {path}")
