"""The stylus ball's rigid hydroelastic mesh: Drake's sphere tessellation, scaled to the sphere.

Drake meshes a rigid hydroelastic sphere by refining an octahedron L times (each triangle into
four, the new vertices pushed out onto the sphere), L the smallest level whose equator edges are
no longer than ``resolution_hint`` (``geometry/proximity/make_sphere_mesh.h``). Every vertex lies
on the sphere, so the polyhedron is inside it. Pressed d into a compliant body, the hydroelastic
force is (E/H) times the volume of the polyhedron below the body's surface (docs/design.md §5),
so every cap comes out low: 4.5 % at 1 mm with the R/5 mesh (512 triangles), 1.2 % with R/10
(2048). Past d = R only the tip hemisphere's polygons count, and the force grows with the area
of the equator's polygon (the vertices in the plane through the centre normal to the stylus
axis), 0.6 % (R/5) and 0.2 % (R/10) short of pi R^2.

:func:`ball_polyhedron` scales the vertices about the centre to undo both: every vertex by the
factor that makes the polyhedron's volume the sphere's (so the facets lie on the sphere on
average and the caps match), except the equator's, scaled so their polygon's area is pi R^2.
At R/5 every cap from 1 mm to R and every column past it is then within 0.15 % of the sphere's
(computed; the tip pokes out 20 um, so caps under 0.5 mm read 1-2.5 % high), and the slope of a
4 mm press within 0.1 %. Both poles are vertices on the mesh's z axis, the stylus axis, so the
tip that presses is the same in every probe direction.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common import MemoryFile
from pydrake.geometry import InMemoryMesh, Mesh

#: The octahedron: vertices on the unit axes, triangles counter-clockwise seen from outside.
_OCTAHEDRON_VERTICES = ((1, 0, 0), (0, 1, 0), (-1, 0, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))
_OCTAHEDRON_TRIANGLES = (
    (0, 1, 4),
    (1, 2, 4),
    (2, 3, 4),
    (3, 0, 4),
    (1, 0, 5),
    (2, 1, 5),
    (3, 2, 5),
    (0, 3, 5),
)


def refinement_level(radius: float, resolution_hint: float) -> int:
    """Drake's refinement level of a sphere mesh: equator edges <= ``resolution_hint`` (m),
    at most 8."""
    if not (radius > 0 and resolution_hint > 0):
        raise ValueError(f"radius and resolution_hint must be > 0, got {radius}, {resolution_hint}")
    edge = min(resolution_hint, 2.0 * radius)
    level = math.ceil(math.log2(math.pi / math.asin(edge / (2.0 * radius)))) - 2
    return min(max(0, level), 8)


def unit_sphere_tessellation(level: int) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (n, 3), triangles (m, 3)) of the octahedron refined ``level`` times, every
    vertex on the unit sphere, triangles outward (8 * 4**level of them)."""
    vertices = [np.array(v, dtype=float) for v in _OCTAHEDRON_VERTICES]
    triangles = list(_OCTAHEDRON_TRIANGLES)
    for _ in range(level):
        midpoints: dict[tuple[int, int], int] = {}
        refined = []
        for a, b, c in triangles:
            ab, bc, ca = (_midpoint(vertices, midpoints, i, j) for i, j in ((a, b), (b, c), (c, a)))
            refined += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        triangles = refined
    return np.array(vertices), np.array(triangles, dtype=int)


def _midpoint(vertices: list, midpoints: dict, a: int, b: int) -> int:
    """Index of the vertex splitting edge (a, b), pushed out onto the unit sphere; added once."""
    key = (min(a, b), max(a, b))
    if key not in midpoints:
        m = vertices[a] + vertices[b]
        vertices.append(m / np.linalg.norm(m))
        midpoints[key] = len(vertices) - 1
    return midpoints[key]


def polyhedron_volume(vertices: np.ndarray, triangles: np.ndarray) -> float:
    """Volume of a closed, outward-oriented triangle mesh (units of ``vertices`` cubed)."""
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def ball_polyhedron(radius: float, resolution_hint: float) -> tuple[np.ndarray, np.ndarray]:
    """Drake's tessellation of a sphere of ``radius`` (m) at ``resolution_hint`` (m), scaled as
    the module docstring says: every vertex so the polyhedron's volume is (4/3) pi radius^3,
    the equator's (z = 0) so their polygon's area is pi radius^2."""
    level = refinement_level(radius, resolution_hint)
    vertices, triangles = unit_sphere_tessellation(level)
    volume_scale = (4.0 / 3.0 * math.pi / polyhedron_volume(vertices, triangles)) ** (1.0 / 3.0)
    sides = 4 * 2**level
    area_scale = math.sqrt(2.0 * math.pi / (sides * math.sin(2.0 * math.pi / sides)))
    equator = np.abs(vertices[:, 2]) < 1e-12
    scale = np.where(equator, area_scale, volume_scale)
    return radius * scale[:, None] * vertices, triangles


def obj_text(vertices: np.ndarray, triangles: np.ndarray) -> str:
    """The mesh as Wavefront OBJ text (1-based faces)."""
    lines = [f"v {x:.12g} {y:.12g} {z:.12g}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in triangles]
    return "\n".join(lines) + "\n"


def ball_shape(radius: float, resolution_hint: float) -> Mesh:
    """The stylus ball's collision shape: :func:`ball_polyhedron` as an in-memory OBJ mesh
    (Drake uses a rigid hydroelastic OBJ's triangles as they are)."""
    text = obj_text(*ball_polyhedron(radius, resolution_hint))
    return Mesh(InMemoryMesh(mesh_file=MemoryFile(text, ".obj", "stylus_ball")))
