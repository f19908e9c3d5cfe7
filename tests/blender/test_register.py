"""Register / unregister are clean and repeatable in one process; the GAIP sidebar tab exists."""
import pytest

bpy = pytest.importorskip("bpy")

from blender_support import draw_recorded  # noqa: E402

pytestmark = pytest.mark.blender


def registered(ext):
    return [cls for cls in ext._classes() if cls.is_registered]


def test_register_unregister_twice(extension):
    everything = extension._classes()
    assert everything and registered(extension) == everything
    for _ in range(2):
        extension.unregister()
        assert registered(extension) == []
        assert not hasattr(bpy.types, "GAIP_PT_main")
        assert not hasattr(bpy.types, "GAIP_OT_add_smpl_armature")
        extension.register()
        assert registered(extension) == everything
        assert hasattr(bpy.ops.gaip, "add_smpl_armature") and hasattr(bpy.types, "GAIP_PT_main")


def test_sidebar_tab_holds_the_armature_operator(extension):
    panel = bpy.types.GAIP_PT_main
    assert (panel.bl_space_type, panel.bl_region_type, panel.bl_category) == ('VIEW_3D', 'UI', "GAIP")
    # The operator's naming-scheme enum is what the panel's menu offers.
    scheme = bpy.ops.gaip.add_smpl_armature.get_rna_type().properties["scheme"]
    assert [i.identifier for i in scheme.enum_items] == ["smpl", "smplx", "fbx"]


def test_a_failed_register_leaves_nothing_behind(extension, monkeypatch):
    extension.unregister()
    real = bpy.utils.register_class
    count = []

    def flaky(cls):
        count.append(cls)
        if len(count) == 2:
            raise RuntimeError("boom")
        real(cls)

    monkeypatch.setattr(bpy.utils, "register_class", flaky)
    try:
        with pytest.raises(RuntimeError, match="boom"):
            extension.register()
        assert registered(extension) == []
    finally:
        monkeypatch.undo()
        extension.register()


def test_panel_draws_the_operator_menu(extension):
    """Panels cannot draw headless; call draw() with a recording layout instead."""
    calls = draw_recorded(bpy.types.GAIP_PT_main, bpy.context)
    menus = [c for c in calls if c[0] == "operator_menu_enum"]
    assert menus and menus[0][1] == ("gaip.add_smpl_armature", "scheme")
