"""Corpus cache: manifest, subject splits, incremental rebuild, mirroring (on analytic motion)."""
import io
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from gaip_mocap.gaip_blender import rotations as R
from gaip_mocap.mocap_data.corpus import (VAL_SUBJECTS, build_corpus, clip_arrays, load_clips, mirror_clip,
                                 read_manifest)
from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.fk import forward_kinematics
from gaip_mocap.gaip_blender.skeleton import IMU_JOINTS, MIRROR_PERM, REST_OFFSETS

FILES = ["cmu-cc/001/001_01.bvh", "cmu-cc/002/002_03.bvh", "cmu-cc/002/002_04.bvh",
         "cmu-daz/indian/04.bvh", "cmu-daz/salsa/01.bvh", "cmu-daz/standard.bvh",
         "cmu-expmap/train/walking/walking_1.txt", "cmu-deepmimic/cmu01-09/02/02_01.txt",
         "hdm05/1/HDM_bd_depositFloorR_001_120.amc", "hdm05/1/HDM_dg_depositFloorR_013_120.amc"]
M = np.diag([-1.0, 1.0, 1.0])


def analytic_aa(T, seed):
    rng = np.random.default_rng(seed)
    t = np.arange(T)[:, None, None] / 60.0
    amp, freq, phase = rng.uniform(0, 0.6, (1, 24, 3)), rng.uniform(0.3, 2, (1, 24, 3)), rng.uniform(0, 6, (1, 24, 3))
    aa = amp * np.sin(2 * np.pi * freq * t + phase)
    trans = np.concatenate([0.2 * np.sin(t[:, 0]), 0.05 * np.cos(3 * t[:, 0]), 1.1 * t[:, 0]], axis=1)
    return aa, trans


def analytic_motion(T=90, seed=0):
    aa, trans = analytic_aa(T, seed)
    return SimpleNamespace(local_rots=R.axis_angle_to_matrix(aa), trans=trans, fps=60.0, name="m",
                           subject="", licence="")


def fake_loader(path):
    text = Path(path).read_text()
    if text.startswith("bad"):
        raise InputError("malformed", path=path, line=3)
    seed, T = map(int, text.split())
    return analytic_motion(T, seed)


def fake_lister(root):
    return [p for p in Path(root).rglob("*") if p.is_file()]


@pytest.fixture
def tree(tmp_path):
    root = tmp_path / "mocap"
    for i, rel in enumerate(FILES):
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(f"{i} {60 + 7 * i}")
    return root


def build(root, out, **kw):
    log = io.StringIO()
    m = build_corpus(root, out, loader=fake_loader, lister=fake_lister, stream=log, every=2, **kw)
    return m, log.getvalue()


def test_manifest_splits_and_arrays(tree, tmp_path):
    out = tmp_path / "cache"
    manifest, log = build(tree, out)
    on_disk = read_manifest(out)
    assert on_disk["version"] == 1
    clips = {c["file"]: c for c in on_disk["clips"]}
    assert "cmu-daz/standard.bvh" not in clips and "cmu-deepmimic/cmu01-09/02/02_01.txt" not in clips
    assert [s["file"] for s in on_disk["skipped"]] == ["cmu-daz/standard.bvh"]
    assert clips["cmu-cc/001/001_01.bvh"]["split"] == "val" and "cmu:1" in VAL_SUBJECTS
    assert clips["cmu-daz/indian/04.bvh"]["split"] == "val"
    assert clips["cmu-cc/002/002_03.bvh"]["split"] == "train"
    assert clips["hdm05/1/HDM_bd_depositFloorR_001_120.amc"]["split"] == "crosslab"
    assert clips["hdm05/1/HDM_dg_depositFloorR_013_120.amc"]["subject"] == "hdm05:dg"
    assert "CC BY-SA" in clips["hdm05/1/HDM_dg_depositFloorR_013_120.amc"]["licence"]
    assert "mocap.cs.cmu.edu" in clips["cmu-daz/salsa/01.bvh"]["licence"]
    # split by subject: no subject in two splits
    by_subject = {}
    for c in on_disk["clips"]:
        by_subject.setdefault(c["subject"], set()).add(c["split"])
    assert all(len(s) == 1 for s in by_subject.values())
    for c in on_disk["clips"]:
        for key in ("id", "file", "source", "subject", "split", "frames", "minutes", "licence", "fps"):
            assert key in c
        assert c["minutes"] == pytest.approx(c["frames"] / 3600, abs=1e-4)
        with np.load(out / "clips" / f"{c['id']}.npz") as z:
            T = c["frames"]
            shapes = {k: z[k].shape for k in z.files}
            assert shapes == {"ori": (T, 6, 3, 3), "acc": (T, 6, 3), "pose": (T, 24, 3, 3),
                              "trans": (T, 3), "joints": (T, 24, 3)}
            assert all(z[k].dtype == np.float32 for k in z.files)
            glob, pos = forward_kinematics(z["pose"], z["trans"])
            assert np.abs(pos - z["joints"]).max() < 1e-4
            assert np.abs(glob[:, list(IMU_JOINTS)] - z["ori"]).max() < 1e-5
    assert "ETA" in log and f"[{len(clips):4d}/{len(clips)}]" in log
    assert manifest["totals"]["crosslab"]["clips"] == 2


def test_deepmimic_only_on_request(tree, tmp_path):
    manifest, _ = build(tree, tmp_path / "c", include_deepmimic=True)
    dm = [c for c in manifest["clips"] if c["source"] == "cmu-deepmimic"]
    assert len(dm) == 1 and dm[0]["subject"] == "cmu:2" and dm[0]["split"] == "train"


def test_rebuild_is_incremental(tree, tmp_path):
    out = tmp_path / "cache"
    first, _ = build(tree, out)
    n = len(first["clips"])
    assert first["_stats"]["built"] == n
    again, _ = build(tree, out)
    assert again["_stats"] == {"built": 0, "reused": n, "failed": 0, "skipped": 1}
    changed = tree / "cmu-cc/002/002_03.bvh"
    changed.write_text("42 75")
    (tree / "cmu-cc/002/002_04.bvh").unlink()
    third, _ = build(tree, out)
    assert third["_stats"]["built"] == 1 and third["_stats"]["reused"] == n - 2
    entry = next(c for c in third["clips"] if c["file"] == "cmu-cc/002/002_03.bvh")
    assert entry["frames"] == 75
    assert not (out / "clips" / "cmu-cc__002__002_04.npz").exists()


def test_bad_clip_is_reported_not_fatal(tree, tmp_path):
    (tree / "cmu-cc/002/002_04.bvh").write_text("bad file")
    manifest, log = build(tree, tmp_path / "cache")
    reasons = {s["file"]: s["reason"] for s in manifest["skipped"]}
    assert "line 3" in reasons["cmu-cc/002/002_04.bvh"] and "skipped cmu-cc/002/002_04.bvh" in log
    assert manifest["_stats"]["failed"] == 0
    assert len(manifest["clips"]) == 7


def symmetric_offsets():
    off = np.array(REST_OFFSETS)
    return 0.5 * (off + off[MIRROR_PERM] @ M)


def mirrored_motion(aa, trans, offsets):
    """Mirror image built from axis-angles: reflecting a rotation maps its axis-angle a to -M a."""
    aa_m = -(aa[:, MIRROR_PERM] @ M)
    root = offsets[0]
    return SimpleNamespace(local_rots=R.axis_angle_to_matrix(aa_m), trans=(trans + root) @ M - root, fps=60.0)


def test_mirror_twice_is_identity():
    clip = clip_arrays(analytic_motion())
    clip["id"] = "x"
    back = mirror_clip(mirror_clip(clip))
    assert back["id"] == "x" and back["mirrored"] is False
    for k in ("ori", "acc", "pose", "joints"):
        assert np.array_equal(back[k], clip[k])
    assert np.allclose(back["trans"], clip["trans"], atol=1e-6)
    once = mirror_clip(clip)
    assert once["id"] == "x__mirror" and once["mirrored"] is True
    assert not np.allclose(once["acc"], clip["acc"])


def test_mirrored_clip_equals_synthesis_from_mirrored_motion():
    aa, trans = analytic_aa(120, 5)
    sym = symmetric_offsets()
    motion = SimpleNamespace(local_rots=R.axis_angle_to_matrix(aa), trans=trans, fps=60.0)
    mirrored = mirror_clip(clip_arrays(motion, offsets=sym), offsets=sym)
    direct = clip_arrays(mirrored_motion(aa, trans, sym), offsets=sym)
    for k in ("ori", "acc", "pose", "trans", "joints"):
        assert np.abs(mirrored[k] - direct[k]).max() < 2e-4, k
    # left/right really swapped: the mirrored left wrist is the reflected right wrist
    orig = clip_arrays(motion, offsets=sym)
    assert np.allclose(mirrored["joints"][:, 20, 0], -orig["joints"][:, 21, 0], atol=1e-6)
    # with SMPL's slightly asymmetric neutral offsets, orientations still match exactly and
    # accelerations to within the asymmetry
    mirrored = mirror_clip(clip_arrays(motion))
    direct = clip_arrays(mirrored_motion(aa, trans, REST_OFFSETS))
    assert np.abs(mirrored["ori"] - direct["ori"]).max() < 1e-5
    err = np.linalg.norm(mirrored["acc"] - direct["acc"], axis=-1)
    scale = np.linalg.norm(direct["acc"], axis=-1)
    assert np.median(err) < 0.05 * np.median(scale)


def test_load_clips_splits_and_mirror(tree, tmp_path):
    out = tmp_path / "cache"
    build(tree, out)
    train = load_clips(out, "train")
    assert {c["split"] for c in train} == {"train"} and len(train) == 4
    both = load_clips(out, ["val", "crosslab"])
    assert len(both) == 4
    doubled = load_clips(out, "train", mirror=True)
    assert len(doubled) == 8 and sum(c["mirrored"] for c in doubled) == 4
    m = next(c for c in doubled if c["id"] == train[0]["id"] + "__mirror")
    assert np.array_equal(m["acc"], mirror_clip(train[0])["acc"])
    # stored mirrored copies are used instead of mirroring at load time, never doubled twice
    out2 = tmp_path / "cache2"
    build(tree, out2, mirror=True)
    assert len(load_clips(out2, "train")) == 4
    stored = load_clips(out2, "train", mirror=True)
    assert len(stored) == 8
    s = next(c for c in stored if c["id"] == m["id"])
    assert np.array_equal(s["acc"], m["acc"])
    with pytest.raises(InputError, match="manifest"):
        load_clips(tmp_path / "nothing", "train")


def test_load_clips_by_subject_and_selection_group(tree, tmp_path):
    from gaip_mocap.mocap_data.corpus import SELECT_SUBJECTS
    out = tmp_path / "cache"
    build(tree, out)
    crosslab = load_clips(out, "crosslab")
    assert sorted(c["subject"] for c in crosslab) == ["hdm05:bd", "hdm05:dg"]
    select, report = load_clips(out, "crosslab_select"), load_clips(out, "crosslab_report")
    assert [c["subject"] for c in select] == ["hdm05:bd"] and SELECT_SUBJECTS == ("hdm05:bd",)
    assert [c["subject"] for c in report] == ["hdm05:dg"]
    # a subject id works beside split names, as a config's train_split gives it
    mixed = load_clips(out, ["train", "hdm05:dg"])
    assert len(mixed) == 5 and {c["split"] for c in mixed} == {"train", "crosslab"}
    assert load_clips(out, "hdm05:nobody") == []
    from gaip_mocap.mocap_data.corpus import in_selection
    assert not in_selection({"split": "train", "subject": "val"}, "val")   # a split name is only a split
    assert in_selection({"split": "train", "subject": "cmu:2"}, "cmu:2")


def test_trim_edges_drops_tpose_start_and_end_jump():
    from gaip_mocap.mocap_data.corpus import trim_edges
    m = analytic_motion(200, 2)
    assert trim_edges(m.local_rots, m.trans) == (0, 200)
    local, trans = m.local_rots.copy(), m.trans.copy()
    local[0] = np.eye(3)  # a T-pose reference frame in front of the motion ...
    local[1] = R.axis_angle_to_matrix(0.5 * R.matrix_to_axis_angle(local[2]))  # ... and a blend frame
    local[1, 16] = R.axis_rotation("Z", 1.2)
    trans[-1] += 0.5  # the root jumps on the last frame
    start, stop = trim_edges(local, trans)
    assert (start, stop) == (2, 199)
    local[100, 18] = R.axis_rotation("X", np.pi)  # a flip in the middle is kept (reported, not cut)
    assert trim_edges(local, trans) == (2, 199)


def test_build_trims_and_reports_quality(tree, tmp_path):
    def loader(path):
        m = fake_loader(path)
        m.local_rots[0] = np.eye(3)
        m.local_rots[0, 0] = R.axis_rotation("Y", 2.0)  # first frame far from the second
        return m
    manifest = build_corpus(tree, tmp_path / "c", loader=loader, lister=fake_lister, stream=io.StringIO())
    for c in manifest["clips"]:
        assert c["trimmed"] == [1, 0]
        assert c["frames"] == int((tree / c["file"]).read_text().split()[1]) - 1
        assert 0 < c["max_step_deg"] < 30 and c["max_acc"] > 0


def test_trim_edges_on_a_short_clip_cuts_the_near_end():
    from gaip_mocap.mocap_data.corpus import trim_edges
    m = analytic_motion(40, 3)
    local = m.local_rots.copy()
    local[-3:, 18] = R.axis_rotation("X", np.pi / 2)  # jump two frames before the end
    assert trim_edges(local, m.trans) == (0, 37)
    local = m.local_rots.copy()
    local[:3, 18] = R.axis_rotation("X", np.pi / 2)
    assert trim_edges(local, m.trans) == (3, 40)


FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "mocap"


@pytest.mark.skipif(not FIXTURES.is_dir(), reason="mocap fixtures not present")
def test_cli_build_on_real_fixture_clips(tmp_path, capsys):
    from gaip_mocap.devtools.cli import main
    out = tmp_path / "cache"
    assert main(["corpus", "build", "--root", str(FIXTURES), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "clips built" in text and "train" in text
    clips = load_clips(out, None)
    assert len(clips) >= 3
    for c in clips:
        glob, pos = forward_kinematics(c["pose"], c["trans"])
        assert np.abs(pos - c["joints"]).max() < 1e-4
        assert np.abs(glob[:, list(IMU_JOINTS)] - c["ori"]).max() < 1e-5
        assert np.isfinite(c["acc"]).all() and np.linalg.norm(c["acc"], axis=-1).max() < 200
    assert main(["corpus", "info", str(out)]) == 0
    assert main(["corpus", "build", "--root", str(FIXTURES), "--out", str(out)]) == 0
    assert f"0 clips built, {len(clips)} unchanged" in capsys.readouterr().out


def test_a_flip_a_second_into_a_short_clip_is_not_an_edge():
    from gaip_mocap.mocap_data.corpus import trim_edges
    m = analytic_motion(106, 4)
    local = m.local_rots.copy()
    local[47:53, 1] = local[47:53, 1] @ R.axis_rotation("Y", np.pi)  # a twist flip mid-squat
    assert trim_edges(local, m.trans) == (0, 106)


def test_anatomy_failures_are_left_out_and_listed(tree, tmp_path):
    """A clip whose knees flex about SMPL z (a thigh twisted 90 deg) is not trained on; the build says
    so and the manifest lists it under "anatomy_excluded"."""
    from gaip_mocap.mocap_data.motion.anatomy import judge
    bad = "cmu-cc/002/002_03.bvh"

    def loader(path):
        m = fake_loader(path)
        m.reference = "synthesized"
        if Path(path).as_posix().endswith(bad):
            m.local_rots[:, 4] = R.axis_angle_to_matrix(np.array([0.0, 0.0, np.radians(60)]))
            m.anatomy = judge(m.local_rots)
        else:
            m.anatomy = judge(np.broadcast_to(np.eye(3), m.local_rots.shape))  # nothing flexes: not judged
        return m

    log = io.StringIO()
    out = tmp_path / "cache"
    manifest = build_corpus(tree, out, loader=loader, lister=fake_lister, stream=log, every=2)
    assert bad not in {c["file"] for c in manifest["clips"]} and len(manifest["clips"]) == len(FILES) - 3
    excluded = read_manifest(out)["anatomy_excluded"]
    assert [e["file"] for e in excluded] == [bad] and "knees bend about SMPL x" in excluded[0]["reason"]
    assert excluded[0]["anatomy"]["knee"]["verdict"] == "FAIL" and excluded[0]["reference"] == "synthesized"
    assert manifest["_stats"]["failed"] == 0 and bad not in {s["file"] for s in manifest["skipped"]}
    assert f"left out of training {bad}" in log.getvalue() and '"tpose_file"' in log.getvalue()
