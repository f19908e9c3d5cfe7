"""The mannequin's capsules (numpy): closed meshes whose every vertex is `radius` from its segment."""
import numpy as np

from gaip_mocap.gaip_blender import mannequin
from gaip_mocap.gaip_blender.blender_space import rest_bone_layout


def point_segment_distance(p, a, b):
    ab = b - a
    t = np.clip(((p - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=-1)


def test_capsule_vertices_lie_on_the_capsule_and_the_mesh_is_closed():
    rng = np.random.default_rng(0)
    for _ in range(5):
        a, b = rng.normal(size=3), rng.normal(size=3)
        r = rng.uniform(0.02, 0.2)
        v, f = mannequin.capsule(a, b, r, sides=8, rings=3)
        assert np.allclose(point_segment_distance(v, a, b), r, atol=1e-12)
        edges = {}
        for face in f:
            for i in range(len(face)):
                e = tuple(sorted((face[i], face[(i + 1) % len(face)])))
                edges[e] = edges.get(e, 0) + 1
        assert set(edges.values()) == {2}  # every edge shared by two faces: watertight
        assert len(v) - len(edges) + len(f) == 2  # Euler characteristic of a sphere


def test_whole_mannequin_is_light_and_every_bone_but_none_gets_vertices():
    heads, tails = rest_bone_layout()
    verts, faces, owner, parts = mannequin.build(heads, tails)
    assert len(verts) < 5000 and len(faces) < 5000
    assert set(owner) == set(range(24))
    for j, p0, p1, r in parts:
        assert np.allclose(point_segment_distance(verts[owner == j], p0, p1), r, atol=1e-9)
