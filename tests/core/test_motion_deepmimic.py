"""DeepMimic JSON reader (humanoid3d): a real cmu-deepmimic clip against an FK of the raw JSON written
here from the vendor's character file (docs/references.md#deepmimic-motion), listing, malformed files."""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.fk import forward_kinematics
from gaip_mocap.gaip_blender.skeleton import REST_OFFSETS
from gaip_mocap.mocap_data.motion import iter_motion_files, load_smpl_motion, read_source

CORPUS = Path(__file__).resolve().parents[3] / "shared" / "data" / "mocap"
DM = CORPUS / "cmu-deepmimic"
CLIP = DM / "cmu15-19" / "16" / "16_35.txt"
SHORT = DM / "cmu15-19" / "16" / "16_48.txt"
needs_clip = pytest.mark.skipif(not CLIP.is_file(), reason=f"shared mocap corpus not present ({CLIP})")

# humanoid3d (arpspoof/Jump @ 1c9c1bd, data/characters/humanoid3d.txt): name, parent, kind, attach
SKEL = [("root", None, "root", (0, 0, 0)), ("chest", "root", "sph", (0, 0.236151, 0)),
        ("neck", "chest", "sph", (0, 0.223894, 0)), ("right_hip", "root", "sph", (0, 0, 0.084887)),
        ("right_knee", "right_hip", "rev", (0, -0.421546, 0)), ("right_ankle", "right_knee", "sph", (0, -0.40987, 0)),
        ("right_shoulder", "chest", "sph", (-0.02405, 0.2435, 0.18311)),
        ("right_elbow", "right_shoulder", "rev", (0, -0.274788, 0)),
        ("right_wrist", "right_elbow", "fix", (0, -0.258947, 0)), ("left_hip", "root", "sph", (0, 0, -0.084887)),
        ("left_knee", "left_hip", "rev", (0, -0.421546, 0)), ("left_ankle", "left_knee", "sph", (0, -0.40987, 0)),
        ("left_shoulder", "chest", "sph", (-0.02405, 0.2435, -0.18311)),
        ("left_elbow", "left_shoulder", "rev", (0, -0.274788, 0)),
        ("left_wrist", "left_elbow", "fix", (0, -0.258947, 0)),
        ("head", "neck", "fix", (0, 0.175, 0))]  # the neck body's centre (BodyDefs)
# DeepMimic world (x forward, y up, z right) -> SMPL world (x left, y up, z forward)
TO_SMPL = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
# SMPL bone (joint a -> b) and the DeepMimic segment it must lie along
BONES = {"left thigh": ((1, 4), ("left_hip", "left_knee")), "right thigh": ((2, 5), ("right_hip", "right_knee")),
         "left shin": ((4, 7), ("left_knee", "left_ankle")), "right shin": ((5, 8), ("right_knee", "right_ankle")),
         "left upper arm": ((16, 18), ("left_shoulder", "left_elbow")),
         "right upper arm": ((17, 19), ("right_shoulder", "right_elbow")),
         "left forearm": ((18, 20), ("left_elbow", "left_wrist")),
         "right forearm": ((19, 21), ("right_elbow", "right_wrist")),
         "neck": ((12, 15), ("neck", "head")), "spine": ((3, 12), ("chest", "neck"))}


def _quat(q):
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def dm_fk(frame):
    """Joint positions {name: xyz} of one raw frame (duration first), DeepMimic world, metres."""
    vals, col = frame[1:], 0
    glob, pos = {}, {}
    for name, parent, kind, off in SKEL:
        if kind == "root":
            pos[name], glob[name] = np.array(vals[0:3]), _quat(vals[3:7])
            col = 7
            continue
        if kind == "sph":
            local, col = _quat(vals[col:col + 4]), col + 4
        elif kind == "rev":
            local, col = _rz(vals[col]), col + 1
        else:
            local = np.eye(3)
        pos[name] = pos[parent] + glob[parent] @ np.array(off, float)
        glob[name] = glob[parent] @ local
    assert col == 43
    return pos


def _angle(a, b):
    return np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1)))


@pytest.fixture(scope="module")
def clip():
    raw = json.loads(CLIP.read_text())["Frames"]
    motion = load_smpl_motion(CLIP)
    glob, pos = forward_kinematics(motion.local_rots, motion.trans)
    return raw, motion, glob, pos


@needs_clip
def test_frames_fps_and_axes(clip):
    raw, motion, _, _ = clip
    src = read_source(CLIP)
    assert src.fmt == "deepmimic" and src.num_frames == len(raw) == 40
    assert src.fps == pytest.approx(1.0 / raw[0][0]) and src.fps == pytest.approx(30.0, abs=1e-4)
    assert motion.source_fps == 30.0 and motion.fps == 60.0 and motion.num_frames == 2 * 40 - 1
    assert motion.skeleton_map == "deepmimic-humanoid3d" and motion.reference == "zero"
    np.testing.assert_allclose(motion.extra["axes"], TO_SMPL, atol=1e-12)  # left -z, up +y, forward +x
    assert motion.extra["units_to_m"] == 1.0
    assert motion.anatomy.ok and motion.anatomy.judged


@needs_clip
def test_bones_follow_an_independent_fk_of_the_json(clip):
    raw, _, _, pos = clip
    for f in (0, 13, 26, 39):                      # 60 fps frame 2f is 30 fps frame f
        dm = {k: TO_SMPL @ v for k, v in dm_fk(raw[f]).items()}
        for bone, ((a, b), (sa, sb)) in BONES.items():
            err = _angle(pos[2 * f, b] - pos[2 * f, a], dm[sb] - dm[sa])
            assert err < 2.0, f"frame {f} {bone}: {err:.2f} deg off the DeepMimic segment"
        # left/right kept: the SMPL left hip lies on the DeepMimic left hip's side
        assert (pos[2 * f, 1] - pos[2 * f, 2]) @ (dm["left_hip"] - dm["right_hip"]) > 0


@needs_clip
def test_root_follows_hips_scaled_to_smpl_legs(clip):
    raw, motion, _, pos = clip
    dm0, dm1 = dm_fk(raw[0]), dm_fk(raw[-1])
    leg_dm = 0.421546 + 0.40987
    leg_smpl = np.linalg.norm(REST_OFFSETS[4]) + np.linalg.norm(REST_OFFSETS[7])
    hips = lambda d: 0.5 * (d["left_hip"] + d["right_hip"])
    want = TO_SMPL @ (hips(dm1) - hips(dm0)) * leg_smpl / leg_dm
    got = 0.5 * (pos[-1, 1] + pos[-1, 2]) - 0.5 * (pos[0, 1] + pos[0, 2])
    assert np.linalg.norm(want) > 0.5            # the clip does travel
    np.testing.assert_allclose(got, want, atol=0.01)


@needs_clip
def test_knees_and_elbows_bend_anatomically_feet_below_pelvis(clip):
    raw, _, glob, pos = clip
    knees = np.array([[r[20], r[34]] for r in raw])
    elbows = np.array([[r[29], r[43]] for r in raw])
    assert (knees <= 0).all() and (elbows >= 0).all()   # humanoid3d's joint limits
    assert np.abs(knees).max() > 1.0 and elbows.max() > 1.0
    for hip, knee, ankle in ((1, 4, 7), (2, 5, 8)):
        thigh, shin = pos[:, knee] - pos[:, hip], pos[:, ankle] - pos[:, knee]
        flexed = np.array([_angle(a, b) for a, b in zip(thigh, shin)]) > 30
        assert flexed.sum() > 10
        # in the thigh's own frame the shin folds backwards (-z): the knee points forward
        back = np.einsum("tji,tj->ti", glob[:, hip], shin)[:, 2]
        assert (back[flexed] < 0).all()
    for shoulder, elbow, wrist in ((16, 18, 20), (17, 19, 21)):
        upper, fore = pos[:, elbow] - pos[:, shoulder], pos[:, wrist] - pos[:, elbow]
        flexed = np.array([_angle(a, b) for a, b in zip(upper, fore)]) > 30
        assert flexed.sum() > 10
        # in the upper arm's frame (T-pose: forward +z) the forearm folds forward
        fwd = np.einsum("tji,tj->ti", glob[:, shoulder], fore)[:, 2]
        assert (fwd[flexed] > 0).all()
    assert (pos[0, [7, 8], 1] < pos[0, 0, 1] - 0.5).all()
    assert np.mean(pos[:, [7, 8], 1] < pos[:, [0], 1]) > 0.95


# ------------------------------------------------------------------ listing and the corpus
@needs_clip
def test_listed_only_on_request(tmp_path):
    (tmp_path / "cmu-deepmimic" / "s").mkdir(parents=True)
    (tmp_path / "mine").mkdir()
    shutil.copy(SHORT, tmp_path / "cmu-deepmimic" / "s" / "16_48.txt")
    shutil.copy(SHORT, tmp_path / "mine" / "jump.txt")
    (tmp_path / "mine" / "notes.txt").write_text("not motion\n")
    names = lambda it: sorted(p.name for p in it)
    assert names(iter_motion_files(tmp_path)) == ["jump.txt"]
    assert names(iter_motion_files(tmp_path, deepmimic=True)) == ["16_48.txt", "jump.txt"]
    assert names(iter_motion_files(tmp_path / "cmu-deepmimic")) == ["16_48.txt"]


@needs_clip
def test_build_corpus_includes_deepmimic_when_asked(tmp_path):
    import io
    from gaip_mocap.mocap_data.corpus import build_corpus
    root = tmp_path / "mocap"
    (root / "cmu-deepmimic" / "cmu15-19" / "16").mkdir(parents=True)
    shutil.copy(SHORT, root / "cmu-deepmimic" / "cmu15-19" / "16" / "16_48.txt")
    log = io.StringIO()
    none = build_corpus(root, tmp_path / "c0", stream=log)
    assert none["clips"] == []
    m = build_corpus(root, tmp_path / "c1", include_deepmimic=True, stream=log)
    assert [(c["source"], c["subject"]) for c in m["clips"]] == [("cmu-deepmimic", "cmu:16")]
    assert m["clips"][0]["frames"] > 30 and "not supported" not in log.getvalue()


# ------------------------------------------------------------------ malformed files
def _frames(T=5):
    pose = [0.0, 0.9, 0.0, 1, 0, 0, 0] + [1, 0, 0, 0] * 2 + ([1, 0, 0, 0, -0.5, 1, 0, 0, 0, 1, 0, 0, 0, 0.5] * 2)
    assert len(pose) == 43
    return [[1 / 30] + list(pose) for _ in range(T)]


def _write(tmp_path, frames, text=None):
    p = tmp_path / "clip.txt"
    p.write_text(text if text is not None else json.dumps({"Loop": "none", "Frames": frames}))
    return p


def test_synthetic_clip_reads(tmp_path):
    frames = _frames()
    frames[-1][0] = 0.0                            # DeepMimic's last duration is unused
    src = read_source(_write(tmp_path, frames))
    assert src.num_frames == 5 and src.fps == pytest.approx(30.0)
    knee = src.index("left_knee")
    np.testing.assert_allclose(src.local_rots[0, knee], _rz(-0.5), atol=1e-12)
    _, pos = src.fk()
    np.testing.assert_allclose(pos[0, src.index("left_wrist")] - pos[0, src.index("left_elbow")],
                               _rz(0.5) @ [0, -0.258947, 0], atol=1e-9)


@pytest.mark.parametrize("edit, frame, words", [
    (lambda f: f[2].pop(), 2, "expected 44 values"),
    (lambda f: f[1].__setitem__(10, float("nan")), 1, "non-finite"),
    (lambda f: f[3].__setitem__(1, float("inf")), 3, "non-finite"),
    (lambda f: f[3].__setitem__(slice(8, 12), [0, 0, 0, 0]), 3, "zero-norm quaternion"),
    (lambda f: f[4].__setitem__(slice(4, 8), [0, 0, 0, 0]), 4, "zero-norm quaternion"),
    (lambda f: f[2].__setitem__(5, "x"), 2, "non-numeric"),
    (lambda f: f[1].__setitem__(0, 0.05), 1, "differs from frame 0"),
    (lambda f: f[0].__setitem__(0, 0.0), 0, "must be positive"),
])
def test_bad_frames_name_the_frame(tmp_path, edit, frame, words):
    frames = _frames()
    edit(frames)
    path = _write(tmp_path, frames)
    with pytest.raises(InputError, match=words) as exc:
        read_source(path)
    assert exc.value.frame == frame and f"frame {frame}" in str(exc.value) and "clip.txt" in str(exc.value)


def test_zero_quaternion_names_the_joint(tmp_path):
    frames = _frames()
    frames[3][8:12] = [0, 0, 0, 0]
    with pytest.raises(InputError, match="field 'chest'"):
        read_source(_write(tmp_path, frames))


@pytest.mark.parametrize("text, words", [
    ('{"Loop": "none"}', "Frames"), ('{"Frames": []}', "non-empty"), ('{"Frames": [1, 2', "not valid JSON"),
])
def test_bad_documents(tmp_path, text, words):
    with pytest.raises(InputError, match=words):
        read_source(_write(tmp_path, None, text))
