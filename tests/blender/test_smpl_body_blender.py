"""The real SMPL body in Blender, from a SYNTHETIC model file of SMPL's layout (no SMPL data): bones
sit at the shaped joints, vertex groups carry the model's weights, and the posed mesh as Blender
evaluates it equals numpy linear blend skinning of the same pose within 1e-4 m."""
import sys
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "core"))
from smpl_synthetic import synthetic_smpl_arrays, write_npz, write_pkl  # noqa: E402
from conftest import load_extension_package  # noqa: E402
from gaip_mocap.gaip_blender.blender_space import smpl_to_blender  # noqa: E402
from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix  # noqa: E402
from gaip_mocap.gaip_blender.skeleton import rest_joints  # noqa: E402
from gaip_mocap.gaip_blender.smpl_body import load_smpl_body  # noqa: E402
from gaip_mocap.mocap_data.smpl_mesh import smpl_model  # noqa: E402
from gaip_mocap.mocap_data.smpl_mesh import skin  # noqa: E402

ext = load_extension_package()
BETAS = np.array([2.0, -1.5, 1.0, 0.5, -2.0, 1.5, 0.0, -1.0, 2.5, 1.0])


def evaluated_vertices(obj):
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = ev.to_mesh()
    co = np.empty(len(mesh.vertices) * 3)
    mesh.vertices.foreach_get("co", co)
    ev.to_mesh_clear()
    mw = np.array(ev.matrix_world)
    return co.reshape(-1, 3) @ mw[:3, :3].T + mw[:3, 3]


@pytest.fixture
def model_file(tmp_path):
    return write_npz(tmp_path / "synthetic_smpl.npz", synthetic_smpl_arrays(3))


@pytest.mark.blender
@pytest.mark.parametrize("scheme", ["smpl", "smplx"])
def test_posed_body_is_linear_blend_skinning(extension, empty_scene, model_file, scheme):
    arm, body = ext.blender.smpl_body_mesh.build_smpl_body(empty_scene.collection, model_file, BETAS,
                                                        scheme=scheme, location=(0.3, -0.2, 0.1))
    model = smpl_model(load_smpl_body(model_file), BETAS, pose_blend_shapes=False)
    names = ext.blender.armature.ArmatureMap(arm).names
    heads = np.array([np.array(arm.data.bones[n].head_local) for n in names])
    assert np.abs(heads - smpl_to_blender(model.joints)).max() < 1e-6  # bones at the shaped joints
    assert np.abs(model.joints - rest_joints()).max() > 0.01  # the shape moved them off the neutral body
    for j, n in enumerate(names[:3]):  # vertex groups carry the model's weights
        g = body.vertex_groups[n]
        got = np.array([next((e.weight for e in v.groups if e.group == g.index), 0.0) for v in body.data.vertices])
        assert np.abs(got - model.weights[:, j]).max() < 1e-6
    loc = np.array([0.3, -0.2, 0.1])
    rest = evaluated_vertices(body)
    assert np.abs(rest - (smpl_to_blender(model.v_template) + loc)).max() < 1e-5
    rng = np.random.default_rng(11)
    for k in range(3):
        local = axis_angle_to_matrix(rng.normal(scale=0.6, size=(24, 3)))
        trans = rng.normal(scale=0.2, size=3) if k else None
        ext.blender.armature.apply_smpl_pose(arm, local, trans)
        want, _ = skin(model, local[None])
        want = smpl_to_blender(want[0] + (0 if trans is None else trans)) + loc
        got = evaluated_vertices(body)
        assert np.abs(got - want).max() < 1e-4, (k, np.abs(got - want).max())
        assert np.abs(got - rest).max() > 0.05  # the pose did move the mesh


@pytest.mark.blender
def test_operator_adds_the_body_and_refuses_bad_files(extension, empty_scene, tmp_path):
    path = write_pkl(tmp_path / "synthetic_smpl.pkl", synthetic_smpl_arrays(4))
    assert bpy.ops.gaip.add_smpl_body(filepath=str(path), betas=tuple(BETAS), name="Body") == {'FINISHED'}
    arm = bpy.context.view_layer.objects.active
    assert arm.type == 'ARMATURE' and arm["gaip_smpl_model"] == str(path)
    meshes = [c for c in arm.children if c.type == 'MESH']
    assert len(meshes) == 1 and len(meshes[0].data.vertices) == len(synthetic_smpl_arrays(4)["v_template"])
    before = set(bpy.data.objects)
    bad = tmp_path / "bad.npz"
    arrays = synthetic_smpl_arrays(4)
    del arrays["J_regressor"]
    write_npz(bad, arrays)
    with pytest.raises(RuntimeError, match="J_regressor"):
        bpy.ops.gaip.add_smpl_body(filepath=str(bad))
    assert set(bpy.data.objects) == before  # nothing half-built


@pytest.mark.blender
def test_baking_drives_the_body_like_any_smpl_armature(extension, empty_scene, model_file):
    arm, body = ext.blender.smpl_body_mesh.build_smpl_body(empty_scene.collection, model_file, BETAS)
    rng = np.random.default_rng(5)
    local = axis_angle_to_matrix(rng.normal(scale=0.5, size=(4, 24, 3)))
    ext.blender.armature.write_smpl_action(arm, "take", local)
    model = smpl_model(load_smpl_body(model_file), BETAS, pose_blend_shapes=False)
    want, _ = skin(model, local)
    for f in range(4):
        empty_scene.frame_set(1 + f)
        assert np.abs(evaluated_vertices(body) - smpl_to_blender(want[f])).max() < 1e-4
