"""Rig conventions as a property: the same clip said another way retargets to the same SMPL motion.

tests/core/rig_conventions.py re-expresses fixture clips we retarget correctly (cgspeed Daz BVH,
HDM05 ASF/AMC) in other conventions and writes real BVH text; the retargeted SMPL global rotations
must match the original's within 2 deg (median) and 5 deg (p95) per joint, at the same frame times.
"""
import json
from pathlib import Path

import numpy as np
import pytest

from gaip_mocap.gaip_blender.fk import forward_kinematics
from gaip_mocap.gaip_blender.rotations import geodesic_angle, matrix_to_quat, quat_to_matrix, slerp
from gaip_mocap.mocap_data.motion import load_map, load_smpl_motion, read_source
from gaip_mocap.mocap_data.motion.anatomy import judge
from gaip_mocap.mocap_data.motion.retarget import retarget

import rig_conventions as rc

FIX = Path(__file__).resolve().parents[1] / "fixtures" / "mocap"
SOURCES = {"daz": (FIX / "cmu-daz_salsa_01_short.bvh", "cmu-daz"),
           "hdm05": (FIX / "HDM_bd_depositFloorR_001_120_short.amc", "cmu-asf")}
MEDIAN_DEG, P95_DEG = 2.0, 5.0


def smpl_globals(path, smap):
    src = read_source(path)
    res = retarget(src, load_map(smap))
    g, _ = forward_kinematics(res.local_rots, res.trans)
    return g, src.fps, res


def at_times(glob, fps, times):
    """Global rotations (T,24,3,3) at clip times (s), slerped between frames."""
    x = np.asarray(times) * fps
    i0 = np.clip(np.floor(x + 1e-6).astype(int), 0, len(glob) - 1)
    i1 = np.minimum(i0 + 1, len(glob) - 1)
    w = np.clip(x - i0, 0.0, 1.0)
    q = matrix_to_quat(glob)
    return quat_to_matrix(slerp(q[i0], q[i1], np.broadcast_to(w[:, None], (len(x), glob.shape[1]))))


def write_convention(conv, tmp_path, rest=None):
    """The re-expressed clip and its skeleton map, written to tmp_path; returns (clip, map path, rig)."""
    path, map_name = SOURCES[conv.source]
    base = rc.from_source(read_source(path))
    rig = conv.make(base)
    clip = rc.write_bvh(rig, tmp_path / "clip.bvh")
    doc = {"format": "gaip-skeleton-map", "version": 1, "name": "converted",
           **{k: v for k, v in vars(load_map(map_name)).items() if k in ("joints", "rest", "units", "up",
                                                                        "hand_landmarks")}}
    doc["joints"] = {k: v for k, v in doc["joints"].items() if k not in conv.drop_joints}
    if conv.joint_names is not None:
        doc["joints"] = conv.joint_names(doc["joints"])
        doc["hand_landmarks"] = {}
    doc.update(conv.map_changes)
    if conv.bind_file:
        rc.write_bvh(conv.make_bind(base), tmp_path / "bind.bvh")
        doc["rest"] = {"tpose_file": "bind.bvh"}
    if rest is not None:
        doc["rest"] = rest
    smap = tmp_path / "map.json"
    smap.write_text(json.dumps(doc), encoding="utf-8")
    return clip, smap, rig


def convention_errors(conv, tmp_path):
    """Per-joint (median, p95) degrees over the frames both clips share, and the compared joints."""
    clip, smap, rig = write_convention(conv, tmp_path)
    path, map_name = SOURCES[conv.source]
    g0, fps0, _ = smpl_globals(path, map_name)
    g1, _, res = smpl_globals(clip, smap)
    real = ~np.isnan(rig.times)
    err = np.degrees(geodesic_angle(at_times(g0, fps0, rig.times[real]), g1[real]))
    joints = [j for j in range(24) if j not in conv.exclude]
    err = err[:, joints]
    return np.median(err, axis=0), np.percentile(err, 95, axis=0), joints, res


def test_writer_round_trips_the_fixture(tmp_path):
    src = read_source(SOURCES["daz"][0])
    back = read_source(rc.write_bvh(rc.from_source(src), tmp_path / "same.bvh"))
    assert back.names == src.names and np.array_equal(back.parents, src.parents)
    (g0, p0), (g1, p1) = src.fk(), back.fk()
    assert np.degrees(geodesic_angle(g0, g1)).max() < 1e-3 and np.abs(p0 - p1).max() < 1e-4


@pytest.mark.parametrize("conv", rc.CONVENTIONS, ids=[c.name for c in rc.CONVENTIONS])
def test_convention_retargets_like_the_original(conv, tmp_path):
    med, p95, joints, res = convention_errors(conv, tmp_path)
    worst_med, worst_p95 = int(np.argmax(med)), int(np.argmax(p95))
    assert med.max() < MEDIAN_DEG and p95.max() < P95_DEG, (
        f"{conv.name}: worst median {med.max():.2f} deg (SMPL joint {joints[worst_med]}), worst p95 "
        f"{p95.max():.2f} deg (SMPL joint {joints[worst_p95]}); rest pose {res.reference}")


def test_hidden_rest_is_flagged_and_the_hint_named(tmp_path):
    """Bones along +x and no T-pose anywhere: `auto` synthesises a rest that bends the elbows about the
    wrong axis; the anatomy verdict fails and says which hint to add."""
    conv = rc.CONVENTIONS[-1]
    clip, smap, _ = write_convention(conv, tmp_path, rest="auto")
    m = load_smpl_motion(clip, skeleton_map=smap)
    assert m.reference == "synthesized" and not m.anatomy.ok
    from gaip_mocap.mocap_data.motion.anatomy import motion_warning
    warn = motion_warning(m)
    assert "elbow" in warn and '"tpose_file"' in warn and '"tpose_frame"' in warn


def test_mis_twisted_rest_fails_the_anatomy_verdict(tmp_path):
    """A 'T-pose' frame whose thighs and upper arms are turned 90 deg about the bone: directions are
    perfect, the absolute twist is not, and only the anatomy verdict can tell (knees and elbows then
    flex about SMPL z)."""
    from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix
    src = read_source(SOURCES["daz"][0])
    rig = rc.insert_rest(rc.from_source(src))
    local = rig.motion.local_rots
    for name, child in (("lThigh", "lShin"), ("rThigh", "rShin"), ("lShldr", "lForeArm"), ("rShldr", "rForeArm")):
        j, c = src.names.index(name), src.names.index(child)
        axis = src.offsets[c] / np.linalg.norm(src.offsets[c])
        local[0, j] = local[0, j] @ axis_angle_to_matrix(axis * np.pi / 2)
    clip = rc.write_bvh(rig, tmp_path / "twisted.bvh")
    doc = {"joints": load_map("cmu-daz").joints, "rest": {"tpose_frame": 0}}
    good = judge(load_smpl_motion(SOURCES["daz"][0]).local_rots)
    bad = judge(load_smpl_motion(clip, skeleton_map=doc).local_rots[1:])
    assert good.ok and good.judged
    assert not bad.ok and {h.name for h in bad.hinges if not h.ok} == {"knee", "elbow"}


def test_synth_prints_the_anatomy_warning(tmp_path, capsys):
    from gaip_mocap.devtools.cli import main
    from gaip_mocap.gaip_blender.takefile import read_take
    clip, smap, _ = write_convention(rc.CONVENTIONS[-1], tmp_path, rest="auto")
    out = tmp_path / "take.gtake"
    assert main(["synth", str(clip), "--out", str(out), "--skeleton-map", str(smap)]) == 0
    err = capsys.readouterr().err
    assert "warning:" in err and "anatomy FAIL: elbows bend about SMPL y" in err and '"tpose_file"' in err
    assert read_take(out).metadata["anatomy"]["elbow"]["verdict"] == "FAIL"
