"""Mirror mean (gaip_blender/mirror_mean.py and the engine's offline use of it), checked geometrically."""
import numpy as np
import pytest

from gaip_mocap.gaip_blender import mirror_mean as mm
from gaip_mocap.gaip_blender.engine import Engine
from gaip_mocap.gaip_blender.fk import forward_kinematics, global_to_local
from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix, geodesic_angle
from gaip_mocap.mocap_data.corpus import clip_arrays, mirror_clip
from onnx_fixture import tiny_model, tiny_pair  # noqa: F401 (fixtures)


def _pose(num, seed=0, spread=0.5):
    rng = np.random.default_rng(seed)
    return axis_angle_to_matrix(rng.normal(0.0, spread, (num, 24, 3))).astype(np.float32)


def global_rotations(pose):
    return forward_kinematics(pose)[0]


def test_the_row_tree_walks_match_numpy_forward_kinematics():
    pose = _pose(7)
    glob, _ = forward_kinematics(pose)
    rows = mm._global_rows(mm._rows(pose))
    assert np.abs(np.moveaxis(rows, -1, 0) - glob).max() < 1e-5
    assert np.abs(np.moveaxis(mm._local_rows(rows), -1, 0) - pose).max() < 1e-5
    assert np.abs(np.moveaxis(mm._gram_schmidt_rows(rows), -1, 0) - glob).max() < 1e-5


def test_mirrored_pose_is_the_mirror_image_of_the_joints():
    pose = _pose(5, seed=1)
    _, pos = forward_kinematics(pose)
    _, pos_m = forward_kinematics(mm.mirror_pose(pose))
    # SMPL's rest offsets are a few mm asymmetric, so the mirror image of the body is not exactly SMPL
    assert np.abs(mm.mirror_joints(pos - pos[:, :1]) - (pos_m - pos_m[:, :1])).max() < 0.02
    assert np.array_equal(mm.mirror_pose(mm.mirror_pose(pose)), pose)


def test_mirrored_sensors_are_the_mirrored_motions_synthesised_sensors():
    rng = np.random.default_rng(3)
    t = np.linspace(0, 2, 120)
    local = np.repeat(np.eye(3, dtype=np.float64)[None, None], 24, axis=1).repeat(len(t), axis=0)
    swing = np.stack([0.6 * np.sin(2 * np.pi * t), 0.2 * np.cos(3 * t), 0.1 * t], -1)
    for j in (1, 4, 16, 18, 15):
        local[:, j] = axis_angle_to_matrix(swing * rng.uniform(0.5, 1.5))
    from types import SimpleNamespace
    clip = clip_arrays(SimpleNamespace(local_rots=local, trans=np.stack([0.3 * t, 0 * t, 0.5 * t], -1), fps=60.0))
    mirrored = clip_arrays(SimpleNamespace(local_rots=mm.mirror_pose(local), trans=mirror_clip(clip)["trans"],
                                           fps=60.0))
    ori_m, acc_m = mm.mirror_sensors(clip["ori"], clip["acc"])
    assert np.abs(ori_m - mirrored["ori"]).max() < 1e-5
    # the sensor sites of the mirrored body sit a few mm off the mirror image's: the offsets' asymmetry
    assert np.abs(acc_m - mirrored["acc"]).max() < 0.05 * np.abs(mirrored["acc"]).max()


def test_mean_of_agreeing_estimates_is_the_estimate():
    pose = _pose(30, seed=2)
    out = mm.mean_pose(pose, mm.mirror_pose(pose))
    assert out.dtype == np.float32 and out.shape == pose.shape
    assert np.abs(out - pose).max() < 1e-5


def test_mean_lies_between_the_two_world_rotations():
    a = _pose(20, seed=4, spread=0.3)
    ga = global_rotations(a)
    rng = np.random.default_rng(5)
    gb = (ga @ axis_angle_to_matrix(rng.normal(0.0, 0.15, ga.shape[:2] + (3,)))).astype(np.float32)
    b = global_to_local(gb).astype(np.float32)
    go = global_rotations(mm.mean_pose(a, mm.mirror_pose(b)))
    d_ab, d_ao, d_bo = geodesic_angle(ga, gb), geodesic_angle(ga, go), geodesic_angle(gb, go)
    assert (d_ao <= d_ab + 1e-4).all() and (d_bo <= d_ab + 1e-4).all()
    # the mirrored estimate weighs at most half: the mean is nearer the first, and near the midpoint here
    assert (d_ao <= d_bo + 0.1 * d_ab + 1e-4).all()   # (Gram-Schmidt leans to the first column a little)
    moved = d_ab > 0.05
    assert (d_ao[moved] > 0.4 * d_ab[moved]).all()


def test_opposite_estimates_keep_the_first():
    """Where the two world rotations are half a turn apart the mirrored one gets no weight: a joint on which
    the estimates disagree is never flipped between them."""
    a = _pose(6, seed=6, spread=0.3)
    ga = global_rotations(a)
    gb = ga.copy()
    gb[:, 18] = ga[:, 18] @ axis_angle_to_matrix(np.array([0.0, np.pi, 0.0]))   # left elbow, half a turn
    b = global_to_local(gb).astype(np.float32)
    assert np.abs(mm.mirrored_weight(ga, gb)[:, 18]).max() < 1e-6
    out = global_rotations(mm.mean_pose(a, mm.mirror_pose(b)))
    assert np.abs(out[:, 18] - ga[:, 18]).max() < 1e-4
    assert np.abs(out[:, 0] - ga[:, 0]).max() < 1e-6   # the others agree: unchanged


def test_engine_offline_is_the_mean_of_both_passes_in_every_chunk(tiny_model):  # noqa: F811
    rng = np.random.default_rng(7)
    num = 700   # several chunks at chunk 200 + context 40, batched two at a time
    ori = axis_angle_to_matrix(rng.normal(0, 0.4, (num, 6, 3))).astype(np.float32)
    acc = rng.normal(0, 2.0, (num, 6, 3)).astype(np.float32)
    kw = dict(smooth=0, anchor=0, chunk=200, context=40, batch=2)
    on = Engine(*tiny_model, mirror=True, **kw)
    off = Engine(*tiny_model, mirror=False, **kw)
    assert on.mirror and not off.mirror
    plain = off.solve(ori, acc, translation=False).pose
    other = off.solve(*mm.mirror_sensors(ori, acc), translation=False).pose
    got = on.solve(ori, acc, translation=False)
    assert np.abs(got.pose - mm.mean_pose(plain, other)).max() < 1e-5
    assert np.abs(got.pose - plain).max() > 1e-3   # the mirrored pass did change it
    # the joints handed out are the handed-out pose's forward kinematics
    _, pos = forward_kinematics(got.pose)
    assert np.abs(got.joints - (pos - pos[:, :1])).max() < 1e-4


def test_translation_is_the_mean_of_both_passes(tiny_pair):  # noqa: F811
    rng = np.random.default_rng(9)
    ori = axis_angle_to_matrix(rng.normal(0, 0.4, (150, 6, 3))).astype(np.float32)
    acc = rng.normal(0, 2.0, (150, 6, 3)).astype(np.float32)
    on = Engine(*tiny_pair[:2], mirror=True)
    off = Engine(*tiny_pair[:2], mirror=False)
    assert on.translation is not None
    got = on.solve(ori, acc)
    c1 = off.solve(ori, acc).contact
    c2 = off.solve(*mm.mirror_sensors(ori, acc)).contact
    assert np.abs(got.contact - 0.5 * (c1 + mm.mirror_contact(c2))).max() < 1e-5
    assert got.trans is not None and np.isfinite(got.trans).all()


def test_online_solves_never_mirror(tiny_model):  # noqa: F811
    rng = np.random.default_rng(8)
    ori = axis_angle_to_matrix(rng.normal(0, 0.4, (90, 6, 3))).astype(np.float32)
    acc = rng.normal(0, 2.0, (90, 6, 3)).astype(np.float32)
    on = Engine(*tiny_model, mirror=True).solve(ori, acc, mode="online", translation=False).pose
    off = Engine(*tiny_model, mirror=False).solve(ori, acc, mode="online", translation=False).pose
    assert np.array_equal(on, off)


def test_card_can_turn_it_off_and_a_bad_value_is_named(tmp_path, tiny_model):  # noqa: F811
    import json
    import shutil

    from gaip_mocap.gaip_blender.errors import ModelError
    onnx, card = tiny_model
    for value, want in ((False, False), (True, True)):
        d = tmp_path / str(value)
        d.mkdir()
        shutil.copy(onnx, d / "m.onnx")
        c = json.loads(open(card).read())
        c.setdefault("inference", {})["mirror"] = value
        (d / "m.json").write_text(json.dumps(c))
        assert Engine(d / "m.onnx", d / "m.json").mirror is want
        assert Engine(d / "m.onnx", d / "m.json", mirror=not want).mirror is (not want)   # the caller decides
    c["inference"]["mirror"] = "yes"
    (d / "m.json").write_text(json.dumps(c))
    with pytest.raises(ModelError, match="inference.mirror"):
        Engine(d / "m.onnx", d / "m.json")
