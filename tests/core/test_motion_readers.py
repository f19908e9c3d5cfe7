"""Readers: BVH, ASF/AMC, expmap on fixtures and on hand-made files; malformed input errors."""
from pathlib import Path

import numpy as np
import pytest

from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.mocap_data.motion import clip_info, iter_motion_files, read_source
from gaip_mocap.mocap_data.motion.asfamc import read_amc, read_asf
from gaip_mocap.mocap_data.motion.bvh import read_bvh
from gaip_mocap.mocap_data.motion.framerate import true_fps
from gaip_mocap.mocap_data.motion.resample import resample
from gaip_mocap.gaip_blender.rotations import axis_rotation, geodesic_angle

FIX = Path(__file__).resolve().parents[1] / "fixtures" / "mocap"
CORPUS = Path(__file__).resolve().parents[3] / "shared" / "data" / "mocap"

ARM = """HIERARCHY
ROOT hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation
  JOINT upper
  {
    OFFSET 10 0 0
    CHANNELS 3 Xrotation Zrotation Yrotation
    JOINT lower
    {
      OFFSET 0 0 0
      CHANNELS 6 Zrotation Xposition Yposition Zposition Xrotation Yrotation
      End Site
      {
        OFFSET 5 0 0
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.02
1 2 3 0 0 0  0 0 0  0 20 0 0 0 0
0 0 0 90 0 0  0 90 0  0 20 0 0 0 0
"""


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text, encoding="latin-1")
    return p


def test_bvh_channel_orders_and_positions(tmp_path):
    m = read_bvh(write(tmp_path, "arm.bvh", ARM))
    assert m.names == ["hips", "upper", "lower", "lower_end"]
    assert m.fps == pytest.approx(50.0)
    g, p = m.fk()
    # frame 0: no rotation; 'lower' position channels replace its offset
    np.testing.assert_allclose(p[0, 0], [1, 2, 3])
    np.testing.assert_allclose(p[0, 2], [1 + 10 + 20, 2, 3])  # Xposition 20 replaces OFFSET 0 0 0
    np.testing.assert_allclose(p[0, 3], [36, 2, 3])
    # frame 1: root yaw 90 deg about +y turns +x into -z; upper's Zrotation 90 turns +x into +y
    np.testing.assert_allclose(p[1, 1], [0, 0, -10], atol=1e-9)
    np.testing.assert_allclose(p[1, 2], [0, 20, -10], atol=1e-9)
    end_dir = p[1, 3] - p[1, 2]
    np.testing.assert_allclose(end_dir, axis_rotation("Y", np.pi / 2) @ axis_rotation("Z", np.pi / 2) @ [5, 0, 0],
                               atol=1e-9)
    np.testing.assert_allclose(end_dir, [0, 5, 0], atol=1e-9)


@pytest.mark.parametrize("mutate, where", [
    (lambda t: t.replace("OFFSET 10 0 0", "OFFSET 10 zero 0"), "line 8"),
    (lambda t: t.replace("0 0 0 90 0 0", "0 0 0 90 0 x"), "frame 1"),
    (lambda t: t.replace("Frames: 2", "Frames: 3"), "truncated"),
    (lambda t: t.replace("CHANNELS 3 Xrotation", "CHANNELS 3 Wrotation"), "line 9"),
    (lambda t: t.replace("  }\n}\nMOTION", "MOTION"), "missing"),
    (lambda t: t.replace("1 2 3 0 0 0", "1 2 3 0 0"), "frame 0"),
    (lambda t: t.replace("Frame Time: 0.02", "Frame Time: 0"), "positive"),
])
def test_bvh_malformed_names_file_and_place(tmp_path, mutate, where):
    p = write(tmp_path, "bad.bvh", mutate(ARM))
    with pytest.raises(InputError) as exc:
        read_bvh(p)
    assert str(p) in str(exc.value) and where in str(exc.value)


def test_asf_amc_latin1_and_units():
    asf = read_asf(FIX / "HDM_bd.asf")
    assert asf["units_to_m"] == pytest.approx(0.0254 / 0.45)
    raw = (FIX / "HDM_bd_depositFloorR_001_120_short.amc").read_bytes()
    with pytest.raises(UnicodeDecodeError):
        raw.decode("utf-8")
    m = read_amc(FIX / "HDM_bd_depositFloorR_001_120_short.amc", asf)
    assert m.num_frames == 40 and "lradius" in m.names
    # rest pose: ASF bone directions in world; femur + tibia ~ leg length in metres
    _, p = m.rest_pose()
    k = m.units_to_m
    leg = np.linalg.norm(p[0, m.index("lfemur")] - p[0, m.index("lfoot")]) * k
    assert 0.7 < leg < 1.0
    assert p[0, m.index("lhumerus_end") if "lhumerus_end" in m.names else m.index("lradius"), 0] > 0  # left = +x


def test_amc_bad_value_count(tmp_path):
    src = (FIX / "HDM_bd_depositFloorR_001_120_short.amc").read_text(encoding="latin-1")
    lines = src.splitlines()
    i = next(n for n, ln in enumerate(lines) if ln.startswith("lfemur"))
    lines[i] = "lfemur 1.0 2.0"
    (tmp_path / "HDM_bd.asf").write_bytes((FIX / "HDM_bd.asf").read_bytes())
    p = tmp_path / "HDM_bd_x_120.amc"
    p.write_text("\n".join(lines), encoding="latin-1")
    with pytest.raises(InputError) as exc:
        read_source(p)
    assert f"line {i + 1}" in str(exc.value) and "lfemur" in str(exc.value)


def test_expmap_reader_and_errors(tmp_path):
    m = read_source(FIX / "expmap" / "walking" / "walking_1_short.txt")
    assert m.num_frames == 40 and len(m.names) == 38
    _, p = m.fk()
    # the root moves forward while walking: some metres per second, not mm or km
    speed = np.linalg.norm(p[-1, 0] - p[0, 0]) * m.units_to_m / (39 / 120)
    assert 0.3 < speed < 3.0
    (tmp_path / "skeleton.json").write_bytes((FIX / "expmap" / "skeleton.json").read_bytes())
    lines = (FIX / "expmap" / "walking" / "walking_1_short.txt").read_text().splitlines()
    lines[5] = lines[5].rsplit(",", 1)[0]
    bad = tmp_path / "bad.txt"
    bad.write_text("\n".join(lines))
    with pytest.raises(InputError) as exc:
        read_source(bad)
    assert "line 6" in str(exc.value) and "frame 5" in str(exc.value)


def test_expmap_skeleton_refuses_non_finite_numbers(tmp_path):
    """An infinite parent index (JSON 1e999) once escaped as OverflowError (a fuzz finding); an infinite or
    NaN offset would have passed into the forward kinematics."""
    import json
    from gaip_mocap.mocap_data.motion.expmap import load_skeleton
    doc = json.loads((FIX / "expmap" / "skeleton.json").read_text())
    for field, value in (("parent", "1e999"), ("offset", "1e999"), ("offset", "NaN")):
        bad = json.loads(json.dumps(doc))
        bad[field][3] = [0, 0, "X"] if field == "offset" else "X"
        path = tmp_path / f"{field}_{value}.json"
        path.write_text(json.dumps(bad).replace('"X"', value))
        with pytest.raises(InputError) as exc:
            load_skeleton(path)
        assert path.name in str(exc.value) and (field == "parent" or "'offset'" in str(exc.value))


def test_true_fps_and_clip_info():
    assert true_fps(CORPUS / "cmu-daz" / "salsa" / "01.bvh", 120.0) == 60.0
    assert true_fps(CORPUS / "cmu-daz" / "indian" / "04.bvh", 120.0) == 120.0
    assert true_fps(CORPUS / "cmu-cc" / "001" / "001_01.bvh", 59.9988) == 60.0
    assert true_fps(CORPUS / "hdm05" / "1" / "HDM_bd_x_120.amc", 120.0) == 120.0
    assert true_fps("/elsewhere/mine.bvh", 24.0) == 24.0
    info = clip_info(CORPUS / "hdm05" / "1" / "HDM_bd_depositFloorR_001_120.amc")
    assert info.subject == "hdm05:bd" and "CC BY-SA" in info.licence and info.source == "hdm05"
    assert clip_info(CORPUS / "cmu-cc" / "002" / "002_01.bvh").subject == "cmu:2"
    assert clip_info("/elsewhere/mine.bvh").source == "user"


def test_iter_motion_files_on_fixtures():
    files = [p.name for p in iter_motion_files(FIX)]
    assert "walking_1_short.txt" in files and "cmu-cc_002_01_short.bvh" in files
    assert "HDM_bd.asf" not in files and "skeleton.json" not in files


def test_resample_slerp_halfway():
    T = 5
    rots = axis_rotation("Z", np.linspace(0, 1, T))[:, None]          # 0..1 rad over 5 frames
    trans = np.stack([np.linspace(0, 4, T)] * 3, axis=-1)
    r60, t60 = resample(rots, trans, 120.0, 60.0)
    assert r60.shape[0] == 3
    np.testing.assert_allclose(geodesic_angle(r60[:, 0], rots[::2, 0]), 0, atol=1e-9)
    r, t = resample(rots, trans, 30.0, 60.0)                            # upsample: midpoints
    assert r.shape[0] == 9
    assert geodesic_angle(r[1, 0], axis_rotation("Z", 0.125)) < 1e-9
    np.testing.assert_allclose(t[1], [0.5] * 3)
