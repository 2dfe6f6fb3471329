"""Triangle-mesh primitives built in bulk with numpy: capped cylinders and boxes.

All coordinates are world ENU metres (z up). A :class:`MeshParts` is a plain vertex /
triangle pair; many primitives are generated at once and concatenated, so a 50 m forest
(hundreds of trunks) is one vectorised build and one ``RaycastingScene.add_triangles``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CYLINDER_SEGMENTS = 24
"""Facets around a cylinder: the inscribed radius is r * cos(pi / 24) = 0.9914 r."""


@dataclass(frozen=True)
class MeshParts:
    """Vertices (V, 3) float32 metres and triangles (F, 3) int32 (outward winding)."""

    vertices: np.ndarray
    triangles: np.ndarray

    @staticmethod
    def empty() -> MeshParts:
        return MeshParts(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32))

    def __add__(self, other: MeshParts) -> MeshParts:
        return MeshParts(
            np.concatenate([self.vertices, other.vertices]).astype(np.float32),
            np.concatenate([self.triangles, other.triangles + len(self.vertices)]).astype(
                np.int32
            ),
        )


def _batched(template_v: np.ndarray, template_f: np.ndarray, world_v: np.ndarray) -> MeshParts:
    """Stack per-instance vertices (B, Vt, 3) sharing the template's triangles."""
    b, vt = world_v.shape[:2]
    offsets = (np.arange(b) * vt)[:, None, None]
    faces = (template_f[None] + offsets).reshape(-1, 3)
    return MeshParts(world_v.reshape(-1, 3).astype(np.float32), faces.astype(np.int32))


def _unit_cylinder(segments: int) -> tuple[np.ndarray, np.ndarray]:
    """Radius-1 cylinder along +z from z=0 to z=1, capped: ring vertices then 2 centres."""
    a = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    ring = np.stack([np.cos(a), np.sin(a)], axis=1)
    bottom = np.column_stack([ring, np.zeros(segments)])
    top = np.column_stack([ring, np.ones(segments)])
    v = np.vstack([bottom, top, [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]])
    i = np.arange(segments)
    j = (i + 1) % segments
    cb, ct = 2 * segments, 2 * segments + 1
    sides = np.vstack([
        np.column_stack([i, j, j + segments]),
        np.column_stack([i, j + segments, i + segments]),
    ])
    caps = np.vstack([
        np.column_stack([np.full(segments, cb), j, i]),
        np.column_stack([np.full(segments, ct), i + segments, j + segments]),
    ])
    return v, np.vstack([sides, caps])


def cylinders(
    base: np.ndarray, axis: np.ndarray, radius: np.ndarray, segments: int = CYLINDER_SEGMENTS
) -> MeshParts:
    """Capped cylinders from ``base`` (B, 3) along ``axis`` (B, 3; its length is the
    cylinder's length) with ``radius`` (B,), metres."""
    base = np.asarray(base, float).reshape(-1, 3)
    axis = np.asarray(axis, float).reshape(-1, 3)
    radius = np.broadcast_to(np.asarray(radius, float), (len(base),))
    if len(base) == 0:
        return MeshParts.empty()
    tv, tf = _unit_cylinder(segments)
    length = np.linalg.norm(axis, axis=1)
    w = axis / length[:, None]
    # an orthonormal frame (u, v, w) per cylinder
    helper = np.where(np.abs(w[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    u = np.cross(helper, w)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(w, u)
    local = tv[None]  # (1, Vt, 3)
    world = (
        base[:, None, :]
        + (local[..., 0:1] * radius[:, None, None]) * u[:, None, :]
        + (local[..., 1:2] * radius[:, None, None]) * v[:, None, :]
        + (local[..., 2:3] * length[:, None, None]) * w[:, None, :]
    )
    return _batched(tv, tf, world)


def vertical_cylinders(
    xy: np.ndarray, radius: np.ndarray, z0: float | np.ndarray, z1: float | np.ndarray
) -> MeshParts:
    """Upright capped cylinders (trunks, pillars) at ``xy`` (B, 2) from z0 to z1, metres."""
    xy = np.asarray(xy, float).reshape(-1, 2)
    z0 = np.broadcast_to(np.asarray(z0, float), (len(xy),))
    z1 = np.broadcast_to(np.asarray(z1, float), (len(xy),))
    base = np.column_stack([xy, z0])
    axis = np.column_stack([np.zeros((len(xy), 2)), z1 - z0])
    return cylinders(base, axis, radius)


_BOX_V = np.array(
    [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]],
    float,
)
_BOX_F = np.array(
    [
        [0, 2, 1], [0, 3, 2],  # bottom (-z)
        [4, 5, 6], [4, 6, 7],  # top (+z)
        [0, 1, 5], [0, 5, 4],  # -y
        [2, 3, 7], [2, 7, 6],  # +y
        [1, 2, 6], [1, 6, 5],  # +x
        [3, 0, 4], [3, 4, 7],  # -x
    ]
)


def boxes(lo: np.ndarray, hi: np.ndarray) -> MeshParts:
    """Axis-aligned closed boxes from corners ``lo`` (B, 3) to ``hi`` (B, 3), metres."""
    lo = np.asarray(lo, float).reshape(-1, 3)
    hi = np.asarray(hi, float).reshape(-1, 3)
    if len(lo) == 0:
        return MeshParts.empty()
    world = lo[:, None, :] + _BOX_V[None] * (hi - lo)[:, None, :]
    return _batched(_BOX_V, _BOX_F, world)
