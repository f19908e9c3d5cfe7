"""Preferences exist and hold what the issue asks; every property the extension registers has a
tooltip; labels are sentence case, as Blender's messages ("Add SMPL armature", not "Add SMPL Armature")."""
import re

import pytest

bpy = pytest.importorskip("bpy")

# Words that keep their capitals inside a sentence-case label: acronyms and names.
PROPER = {"SMPL", "SMPL-X", "GAIP", "IMU", "IMUs", "BVH", "FBX", "FK", "IK", "ONNX", "URL", "WitMotion",
          "Mixamo", "Rigify", "Blender", "X", "Y", "Z", "N", "T", "A", "DIP", "MVNX", "CSV", "L", "R"}


def declared_properties(extension):
    """(owner, name, rna property) for every property the extension declares or adds to Blender."""
    out = []
    for cls in extension._classes():
        rna = cls.bl_rna
        if issubclass(cls, bpy.types.Operator):  # cls.bl_rna would give Operator's own `name`
            mod, fn = cls.bl_idname.split(".")
            rna = getattr(getattr(bpy.ops, mod), fn).get_rna_type()
        for name in getattr(cls, "__annotations__", {}):
            prop = rna.properties.get(name)
            if prop is not None:
                out.append((cls.__name__, name, prop))
    for owner, attr, _ in extension._properties():
        out.append((owner, attr, getattr(bpy.types, owner).bl_rna.properties[attr]))
    return out


def not_sentence_case(label):
    words = re.findall(r"[A-Za-z][A-Za-z0-9\-']*", label)
    return [w for w in words[1:] if w[0].isupper() and w not in PROPER and not w.isupper()]


@pytest.mark.blender
def test_every_property_has_a_tooltip(extension):
    props = declared_properties(extension)
    assert len(props) > 10
    missing = [f"{owner}.{name}" for owner, name, p in props
               if not p.description.strip() and not p.is_hidden]
    assert not missing, f"properties without a description (tooltip): {missing}"


@pytest.mark.blender
def test_labels_are_sentence_case(extension):
    bad = []
    for cls in extension._classes():
        label = getattr(cls, "bl_label", "")
        if label and not_sentence_case(label) and cls.__name__ != "GAIP_PT_main":  # the product name
            bad.append(f"{cls.__name__}: {label!r}")
    for owner, name, p in declared_properties(extension):
        if p.name and not_sentence_case(p.name):
            bad.append(f"{owner}.{name}: {p.name!r}")
    assert not bad, f"labels not in sentence case: {bad}"


@pytest.mark.blender
def test_preferences_hold_model_protocol_port_fps_and_take_folder(extension):
    ext_prefs = extension.ui.preferences
    cls = ext_prefs.GAIP_AP_preferences
    assert cls.bl_idname == extension.__name__  # bl_idname = the extension's package
    rna = cls.bl_rna.properties
    for name in ("model_file", "protocol", "port", "fps", "take_folder"):
        assert name in rna, name
    assert rna["model_file"].subtype == 'FILE_PATH' and rna["take_folder"].subtype == 'DIR_PATH'
    from gaip_mocap.gaip_blender.devices.reader import DECODERS
    # one registry: the preferences, the live panel and the decoders know the same protocols, same keys
    assert {i.identifier.lower() for i in rna["protocol"].enum_items} == set(DECODERS)
    live_rna = extension.operators.live.GAIP_PG_live.bl_rna.properties["protocol"]
    assert [i.identifier for i in rna["protocol"].enum_items] == [i.identifier for i in live_rna.enum_items]
    # enabled as an add-on, the preferences are found and keep values
    addons = bpy.context.preferences.addons
    entry = addons.get(extension.__name__) or addons.new()
    entry.module = extension.__name__
    get_preferences = extension.blender.preferences.get_preferences
    prefs = get_preferences()
    assert prefs is not None and prefs.fps == 60
    prefs.port = "socket://localhost:7000"
    assert get_preferences().port == "socket://localhost:7000"
    addons.remove(entry)
    assert get_preferences() is None
