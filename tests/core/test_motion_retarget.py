"""Retargeting checked geometrically on the fixture clips (FK positions, not typed numbers)."""
from pathlib import Path

import numpy as np
import pytest

from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.fk import forward_kinematics
from gaip_mocap.mocap_data.motion import detect_map, load_map, load_smpl_motion, read_source
from gaip_mocap.mocap_data.motion.check import check_file
from gaip_mocap.mocap_data.motion.retarget import retarget
from gaip_mocap.gaip_blender.rotations import geodesic_angle

FIX = Path(__file__).resolve().parents[1] / "fixtures" / "mocap"
CLIPS = ["cmu-daz_salsa_01_short.bvh", "cmu-cc_002_01_short.bvh", "HDM_bd_depositFloorR_001_120_short.amc",
         "expmap/walking/walking_1_short.txt"]


@pytest.mark.parametrize("clip", CLIPS)
def test_segment_directions_swaps_twist(clip):
    r = check_file(FIX / clip)
    for seg in ("upper_arm", "forearm", "thigh", "shin", "spine", "neck"):
        v = r[f"dir_{seg}"]
        assert v.size > 0
        assert np.median(v) < 5 and np.percentile(v, 95) < 15, seg
    assert r["swaps"] == 0
    for t in ("forearm", "lower_leg"):
        assert np.percentile(r[f"twist_{t}"], 95) < 15, t
    # absolute twist: SMPL knees flex about +x whatever the rig's own axes
    if r["hinge_knee"].size:
        assert np.median(r["hinge_knee"]) > 0.9


@pytest.mark.parametrize("clip", CLIPS)
def test_load_smpl_motion_shapes_units_and_rate(clip):
    m = load_smpl_motion(FIX / clip)
    assert m.fps == 60.0 and m.local_rots.shape == (m.num_frames, 24, 3, 3) and m.trans.shape == (m.num_frames, 3)
    assert np.allclose(m.local_rots @ np.swapaxes(m.local_rots, -1, -2), np.eye(3), atol=1e-9)
    _, pos = forward_kinematics(m.local_rots, m.trans)
    # +y is up: the head above the pelvis (the HDM05 excerpt bends down to the floor), on legs of
    # SMPL length in metres
    assert np.median(pos[:, 15, 1] - pos[:, 0, 1]) > 0.1
    assert 0.3 < np.median(pos[:, 0, 1] - np.minimum(pos[:, 7, 1], pos[:, 8, 1])) < 1.1
    if clip.endswith(".amc") or clip.endswith(".txt"):  # 40 frames at 120 fps -> 20 at 60
        assert m.num_frames == 20 and m.source_fps == 120.0


def _zero_clip(tmp_path):
    """The daz fixture's skeleton with every channel zero: its rest, which is a T-pose."""
    text = (FIX / "cmu-daz_salsa_01_short.bvh").read_text(encoding="latin-1")
    head, _, motion = text.partition("MOTION")
    n = len(motion.strip().splitlines()[2].split())
    zeros = " ".join(["0"] * n)
    p = tmp_path / "rest.bvh"
    p.write_text(f"{head}MOTION\nFrames: 3\nFrame Time: 0.0166667\n" + f"{zeros}\n" * 3, encoding="latin-1")
    return p


def test_tpose_maps_to_near_identity(tmp_path):
    m = load_smpl_motion(_zero_clip(tmp_path))
    assert m.reference == "zero" and m.skeleton_map == "cmu-daz"
    glob, pos = forward_kinematics(m.local_rots, m.trans)
    assert np.degrees(geodesic_angle(glob[0, 0], np.eye(3))) < 2.0
    for j in (18, 19, 4, 5, 15):  # IMU joints
        assert np.degrees(geodesic_angle(glob[0, j], np.eye(3))) < 20.0
    # geometric T-pose in SMPL's frame: arms along +-x (left = +x), legs down, facing +z
    upper_l = pos[0, 18] - pos[0, 16]
    upper_r = pos[0, 19] - pos[0, 17]
    assert upper_l[0] > 0.95 * np.linalg.norm(upper_l) and upper_r[0] < -0.95 * np.linalg.norm(upper_r)
    shin = pos[0, 7] - pos[0, 4]
    assert shin[1] < -0.95 * np.linalg.norm(shin)
    foot = pos[0, 10] - pos[0, 7]
    assert foot[2] > 0  # toes forward


def test_user_map_tpose_frame_and_errors(tmp_path):
    clip = _zero_clip(tmp_path)
    doc = {"format": "gaip-skeleton-map", "version": 1, "name": "mine",
           "joints": dict(load_map("cmu-daz").joints), "rest": {"tpose_frame": 1}, "units": "cm"}
    m = load_smpl_motion(clip, skeleton_map=doc)
    assert m.reference == "frame 1" and m.skeleton_map == "mine"
    ref = load_smpl_motion(clip)
    assert np.degrees(geodesic_angle(m.local_rots, ref.local_rots)).max() < 1e-6
    broken = dict(doc, joints={k: v for k, v in doc["joints"].items() if k not in ("left_elbow", "head")})
    with pytest.raises(InputError) as exc:
        load_smpl_motion(clip, skeleton_map=broken)
    assert "left_elbow" in str(exc.value) and "head" in str(exc.value)
    with pytest.raises(InputError, match="not SMPL joint names: elbow_l"):
        load_smpl_motion(clip, skeleton_map=dict(doc, joints={"elbow_l": "x"}))
    with pytest.raises(InputError, match="frame 9"):
        load_smpl_motion(clip, skeleton_map=dict(doc, rest={"tpose_frame": 9}))
    bad = tmp_path / "bad.json"
    bad.write_text('{"joints": {"pelvis": "hip",}')
    with pytest.raises(InputError, match="line 1"):
        load_map(bad)


def test_units_do_not_change_rotations():
    src = read_source(FIX / "cmu-cc_002_01_short.bvh")
    smap = detect_map(src.names)
    a = retarget(src, smap)
    b = retarget(src.scaled(0.01), smap)  # the same clip in metres
    assert a.units_to_m == pytest.approx(0.01) and b.units_to_m == 1.0
    assert np.degrees(geodesic_angle(a.local_rots, b.local_rots)).max() < 1e-6
    np.testing.assert_allclose(a.trans, b.trans, atol=1e-9)


def test_unknown_rig_lists_unmapped_joints(tmp_path):
    text = (FIX / "cmu-daz_salsa_01_short.bvh").read_text(encoding="latin-1").replace("lThigh", "Leg01")
    p = tmp_path / "odd.bvh"
    p.write_text(text, encoding="latin-1")
    with pytest.raises(InputError) as exc:
        load_smpl_motion(p)
    assert "left_hip" in str(exc.value)


MIXAMO = {"hip": "Hips", "abdomen": "Spine", "chest": "Spine1", "neck": "Neck", "head": "Head"}
for _s, _S in (("l", "Left"), ("r", "Right")):
    MIXAMO.update({f"{_s}Collar": f"mixamorig:{_S}Shoulder", f"{_s}Shldr": f"mixamorig:{_S}Arm",
                   f"{_s}ForeArm": f"mixamorig:{_S}ForeArm", f"{_s}Hand": f"mixamorig:{_S}Hand",
                   f"{_s}Thigh": f"mixamorig:{_S}UpLeg", f"{_s}Shin": f"mixamorig:{_S}Leg",
                   f"{_s}Foot": f"mixamorig:{_S}Foot", f"{_s}Buttock": f"mixamorig:{_S}HipJoint"})


def test_naming_scheme_detection_matches_builtin(tmp_path):
    """The daz fixture renamed to Mixamo names is detected by naming and retargets the same."""
    import re
    text = (FIX / "cmu-daz_salsa_01_short.bvh").read_text(encoding="latin-1")
    renamed = re.sub(r"\b(ROOT|JOINT) (\S+)", lambda m: f"{m.group(1)} {MIXAMO.get(m.group(2), m.group(2))}", text)
    p = tmp_path / "mixamo.bvh"
    p.write_text(renamed, encoding="latin-1")
    m = load_smpl_motion(p)
    ref = load_smpl_motion(FIX / "cmu-daz_salsa_01_short.bvh")
    assert m.skeleton_map == "auto-named" and ref.skeleton_map == "cmu-daz"
    g, _ = forward_kinematics(m.local_rots, m.trans)
    gr, _ = forward_kinematics(ref.local_rots, ref.trans)
    for j in (0, 4, 5, 15, 16, 17, 18, 19):
        assert np.degrees(geodesic_angle(g[:, j], gr[:, j])).max() < 1.0, j


def test_user_map_tpose_file_and_errors(tmp_path):
    """"tpose_file": the T-pose from another file of the same rig (path relative to the map)."""
    import json
    rest = _zero_clip(tmp_path)
    joints = dict(load_map("cmu-daz").joints)
    (tmp_path / "maps").mkdir()
    smap = tmp_path / "maps" / "mine.json"

    def load(rest_value):
        smap.write_text(json.dumps({"joints": joints, "rest": rest_value}), encoding="utf-8")
        return load_smpl_motion(FIX / "cmu-daz_salsa_01_short.bvh", skeleton_map=smap)

    m = load({"tpose_file": "../rest.bvh", "tpose_frame": 2})
    ref = load_smpl_motion(FIX / "cmu-daz_salsa_01_short.bvh")
    assert m.reference == "file" and ref.reference == "zero"
    assert np.degrees(geodesic_angle(m.local_rots, ref.local_rots)).max() < 1e-6
    for value, needle in (({"tpose_file": 3}, "field 'rest.tpose_file'"),
                          ({"tpose_file": "../rest.bvh", "frame": 0}, "field 'rest'"),
                          ({"tpose_file": "nowhere.bvh"}, "nowhere.bvh"),
                          ({"tpose_file": "../rest.bvh", "tpose_frame": 3}, "frame 3")):
        with pytest.raises(InputError, match=needle.replace("(", r"\(").replace(")", r"\)")):
            load(value)
    partial = tmp_path / "partial.bvh"
    partial.write_text(rest.read_text(encoding="latin-1").replace("lPinky2", "lPinkyTwo"), encoding="latin-1")
    with pytest.raises(InputError, match="lacks joints of the clip: lPinky2"):
        load({"tpose_file": str(partial)})
