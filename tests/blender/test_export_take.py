"""Take export through Blender's own exporters, checked by importing the files back with Blender's
importers and comparing joint positions (world space) frame by frame with the original armature."""
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from conftest import load_extension_package  # noqa: E402
from gaip_mocap.mocap_data.motion import load_smpl_motion  # noqa: E402
import importlib  # noqa: E402
from blender_support import import_back, world_heads  # noqa: E402

ext = load_extension_package()
armature = ext.blender.armature
export = importlib.import_module(ext.__name__ + ".blender.export_take")
FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "mocap" / "cmu-daz_salsa_01_short.bvh"




@pytest.fixture
def take(extension, empty_scene):
    m = load_smpl_motion(FIXTURE)
    obj = armature.build_smpl_armature(empty_scene.collection, "Take", "smpl")
    ext.blender.mannequin_mesh.build_mannequin(obj)
    action = armature.write_smpl_action(obj, "salsa", m.local_rots[:20], m.trans[:20], frame_start=1)
    other = armature.write_smpl_action(obj, "other", m.local_rots[20:25], m.trans[20:25], replace=False)
    return obj, action, other


@pytest.mark.blender
@pytest.mark.parametrize("suffix", [".bvh", ".fbx"])
def test_exported_take_imports_back_with_the_same_joint_positions(take, tmp_path, suffix):
    obj, action, other = take
    names = armature.ArmatureMap(obj).names
    path = export.export_take(obj, action, tmp_path / f"salsa{suffix}")
    assert path.stat().st_size > 1000
    assert obj.animation_data.action == other  # what the armature played before is restored
    obj.animation_data.action = action
    want = {f: world_heads(obj, names, f) for f in (1, 10, 20)}
    back, new = import_back(path)
    assert {b.name for b in back.data.bones} >= set(names)
    for f, w in want.items():
        got = world_heads(back, names, f)
        assert np.abs(got - w).max() < 1e-3, (suffix, f, np.abs(got - w).max())
    if suffix == ".fbx":
        assert [o.type for o in new].count('MESH') == 1  # the mannequin went along


@pytest.mark.blender
def test_unknown_format_and_missing_action_are_clear_errors(take, tmp_path):
    obj, action, _ = take
    with pytest.raises(ext.gaip_blender.errors.InputError, match="use .bvh or .fbx"):
        export.export_take(obj, action, tmp_path / "x.abc")
    with pytest.raises(ext.gaip_blender.errors.InputError, match="no action"):
        export.export_take(obj, None, tmp_path / "x.bvh")
