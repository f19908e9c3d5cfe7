"""Export take (gaip.take_export) from the Takes list: the selected take's Action, played by its
armature, written through Blender's BVH / FBX exporters; read back with Blender's importers, the
joints are where the original armature puts them. The Takes panel draws both export buttons."""
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from conftest import load_extension_package  # noqa: E402
from gaip_mocap.mocap_data.motion import load_smpl_motion  # noqa: E402
from blender_support import import_back, world_heads  # noqa: E402

ext = load_extension_package()
armature = ext.blender.armature
FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "mocap" / "cmu-daz_salsa_01_short.bvh"




@pytest.fixture
def listed_take(extension, empty_scene, tmp_path):
    m = load_smpl_motion(FIXTURE)
    obj = armature.build_smpl_armature(empty_scene.collection, "Performer", "smpl")
    ext.blender.mannequin_mesh.build_mannequin(obj)
    action = armature.write_smpl_action(obj, "salsa_001", m.local_rots[:15], m.trans[:15])
    other = bpy.data.objects.new("Other", bpy.data.armatures.new("Other"))  # not the take's armature
    empty_scene.collection.objects.link(other)
    bpy.context.view_layer.objects.active = other
    s = empty_scene.gaip_live
    item = s.takes.add()
    item.name, item.filepath, item.frames, item.action = "salsa_001", str(tmp_path / "salsa_001.gtake"), 15, action.name
    empty_scene.gaip_live.takes.add().name = "no_action"
    s.takes_index = 0
    return obj, action


@pytest.mark.blender
@pytest.mark.parametrize("fmt", ["BVH", "FBX"])
def test_export_button_writes_the_selected_take(listed_take, tmp_path, fmt):
    obj, action = listed_take
    names = armature.ArmatureMap(obj).names
    assert bpy.ops.gaip.take_export(format=fmt) == {'FINISHED'}  # default: <take>.<fmt> beside the take
    path = tmp_path / f"salsa_001.{fmt.lower()}"
    assert path.is_file()
    want = {f: world_heads(obj, names, f) for f in (1, 8, 15)}
    back, new = import_back(path)
    if fmt == "FBX":
        assert [o.type for o in new].count('MESH') == 1  # mannequin
    for f, w in want.items():
        assert np.abs(world_heads(back, names, f) - w).max() < 1e-3, (fmt, f)


@pytest.mark.blender
def test_chosen_file_gets_the_format_suffix_and_a_take_without_action_is_refused(listed_take, tmp_path):
    assert bpy.ops.gaip.take_export(format='FBX', filepath=str(tmp_path / "out" / "mine")) == {'FINISHED'}
    assert (tmp_path / "out" / "mine.fbx").is_file()
    with pytest.raises(RuntimeError, match="no Action yet"):
        bpy.ops.gaip.take_export(index=1, format='BVH')
    assert not (tmp_path / "no_action.bvh").exists()


class FakeLayout:
    def __init__(self, calls):
        self.calls = calls

    def operator(self, idname, text="", **kw):
        self.calls.append((idname, text))
        return type("Props", (), {})()

    def __getattr__(self, name):
        return lambda *a, **kw: FakeLayout(self.calls)


@pytest.mark.blender
def test_takes_panel_has_both_export_buttons(listed_take):
    calls = []
    panel = type("P", (), {"layout": FakeLayout(calls)})()
    ext.ui.live_panel.GAIP_PT_takes.draw(panel, bpy.context)
    assert ("gaip.take_export", "Export BVH") in calls and ("gaip.take_export", "Export FBX") in calls
