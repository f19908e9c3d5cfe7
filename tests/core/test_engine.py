"""Engine: model verification, offline chunking, the online protocol and the invalid-sample rule."""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from gaip_mocap.gaip_blender import online_protocol as op
from gaip_mocap.gaip_blender.engine import Engine, chunk_plan
from gaip_mocap.gaip_blender.errors import InputError, ModelError
from gaip_mocap.gaip_blender.fk import forward_kinematics, root_relative_joints
from gaip_mocap.gaip_blender.rotations import geodesic_angle
from onnx_fixture import random_take, tiny_model  # noqa: F401 (tiny_model is a fixture)

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture()
def model_copy(tiny_model, tmp_path):
    onnx_path, card_path = tiny_model
    dst = tmp_path / "m.onnx"
    shutil.copy(onnx_path, dst)
    shutil.copy(card_path, tmp_path / "m.json")
    return dst, tmp_path / "m.json"


def mean_angle_deg(a, b):
    return float(np.degrees(geodesic_angle(a, b)).mean())


def test_model_loads_and_verifies(tiny_model):
    eng = Engine(*tiny_model, smooth=0, anchor=0)  # the graph's own output: its root is the pelvis sensor
    assert eng.card["version"].startswith("test-")
    assert eng.session.get_session_options().intra_op_num_threads == 1
    ori, acc = random_take(40)
    pose = eng.solve_offline(ori, acc)
    assert pose.shape == (40, 24, 3, 3)
    # output is rotations; root = pelvis sensor
    assert np.allclose(np.swapaxes(pose, -1, -2) @ pose, np.eye(3), atol=1e-4)
    assert np.allclose(pose[:, 0], ori[:, 5], atol=1e-5)


def test_missing_model_says_what_to_do(tmp_path):
    with pytest.raises(ModelError, match="not found.*export"):
        Engine(tmp_path / "nope.onnx")


def test_corrupt_model_is_refused(model_copy):
    onnx_path, card_path = model_copy
    data = bytearray(onnx_path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    onnx_path.write_bytes(bytes(data))
    with pytest.raises(ModelError, match="sha256.*corrupt"):
        Engine(onnx_path, card_path)


def test_unreadable_graph_with_matching_hash_is_refused(model_copy):
    onnx_path, card_path = model_copy
    onnx_path.write_bytes(b"this is not an onnx graph")
    card = json.loads(card_path.read_text())
    from gaip_mocap.gaip_blender.model_card import sha256_file

    card["sha256"] = sha256_file(onnx_path)
    card_path.write_text(json.dumps(card))
    with pytest.raises(ModelError, match="could not be opened"):
        Engine(onnx_path, card_path)


def test_card_spec_mismatch_is_refused(model_copy):
    onnx_path, card_path = model_copy
    card = json.loads(card_path.read_text())
    card["inputs"]["acc"]["shape"] = ["B", "T", 17, 3]
    card_path.write_text(json.dumps(card))
    with pytest.raises(ModelError, match="acc"):
        Engine(onnx_path, card_path)


def test_card_version_and_keys_checked(model_copy):
    onnx_path, card_path = model_copy
    card = json.loads(card_path.read_text())
    card["card_version"] = 99
    card_path.write_text(json.dumps(card))
    with pytest.raises(ModelError, match="card_version"):
        Engine(onnx_path, card_path)
    del card["sha256"]
    card["card_version"] = 1
    card_path.write_text(json.dumps(card))
    with pytest.raises(ModelError, match="lacks sha256"):
        Engine(onnx_path, card_path)
    card_path.write_text("{not json")
    with pytest.raises(ModelError, match="not valid JSON"):
        Engine(onnx_path, card_path)


def test_chunk_plan_covers_every_frame_once_with_context():
    for num in (1, 100, 511, 512, 513, 1000, 4097):
        plan = chunk_plan(num, 448, 32)
        if num <= 448 + 64:
            assert plan == [(0, 0, num)]        # fits one window: the whole take
            continue
        width = plan[0][2] - plan[0][1] + 64   # one window length for the whole plan (batched)
        cover = np.zeros(num, int)
        for start, c0, c1 in plan:
            cover[c0:c1] += 1
            assert 0 <= start and start + width <= num and c1 - c0 <= 448
            # at least `context` real frames each side, unless the take ends there
            assert c0 - start >= 32 or start == 0
            assert start + width - c1 >= 32 or start + width == num
        assert (cover == 1).all()
    # cores as equal as possible: 1000 frames in chunks of <= 448 are 3 cores of 334/334/332 frames
    assert [c1 - c0 for _, c0, c1 in chunk_plan(1000, 448, 32)] == [334, 334, 332]


def test_chunked_offline_matches_whole_take(tiny_model):
    ori, acc = random_take(1500, seed=3)
    whole = Engine(*tiny_model, chunk=4000).solve_offline(ori, acc)
    chunked_engine = Engine(*tiny_model, chunk=200, context=32, batch=3)
    assert len(chunk_plan(1500, 200, 32)) == 8
    chunked = chunked_engine.solve_offline(ori, acc)
    err = mean_angle_deg(chunked, whole)
    assert err < 0.1, err
    # and chunking is not a no-op: without context the seams differ visibly
    seams = Engine(*tiny_model, chunk=200, context=0).solve_offline(ori, acc)
    assert mean_angle_deg(seams, whole) > err


def _streamed(eng, ori, acc):
    num = len(ori)
    stream = eng.stream()
    streamed, joints = {}, {}
    for t in range(num):
        pose = stream.push(ori[t], acc[t])
        if t < op.LATENCY:
            assert pose is None
        else:
            assert stream.last_frame == t - op.LATENCY
            streamed[t - op.LATENCY] = pose
            joints[t - op.LATENCY] = stream.last_joints
    tail = stream.flush()
    for k, pose in enumerate(tail):
        streamed[num - op.LATENCY + k] = pose
    assert sorted(streamed) == list(range(num))
    return streamed, joints


def _direct(eng, ori, acc, i):
    idx = op.window_indices(i, len(ori))
    return eng.run_windows(ori[idx][None].astype(np.float32), acc[idx][None].astype(np.float32))


def test_online_without_blend_equals_direct_window_evaluation(tiny_model):
    eng = Engine(*tiny_model, online_blend=False, smooth=0, anchor=0)
    num = 60
    ori, acc = random_take(num, seed=5)
    streamed, _ = _streamed(eng, ori, acc)
    batched = eng.solve_online(ori, acc)
    for i in (0, 3, 19, 20, 30, num - 6, num - 1):
        direct, _ = _direct(eng, ori, acc, i)
        assert np.abs(streamed[i] - direct[0, op.OUTPUT_INDEX]).max() < 1e-5
        assert np.abs(batched[i] - direct[0, op.OUTPUT_INDEX]).max() < 1e-5
    # the start really is "first frame repeated into the past"
    assert list(op.window_indices(2, num)[:19]) == [0] * 19


def test_online_blend_is_the_weighted_mean_of_the_windows_holding_the_frame(tiny_model):
    """Frame i = Gram-Schmidt of sum_j w_j * (window read at i - j)[20 + j] / sum_j w_j, w = 5..1, j <= i;
    the stream, the batched take (across a batch boundary) and this direct sum agree."""
    from gaip_mocap.gaip_blender import engine as engine_module
    from gaip_mocap.gaip_blender.rotations import gram_schmidt

    eng = Engine(*tiny_model, smooth=0, anchor=0)  # the blend alone (output smoothing: test_output_smoothing.py)
    num = 60
    ori, acc = random_take(num, seed=5)
    streamed, joints = _streamed(eng, ori, acc)
    batch = engine_module.ONLINE_BATCH
    engine_module.ONLINE_BATCH = 16  # several batches: a frame's windows straddle a batch boundary
    try:
        sol = eng.solve(ori, acc, mode="online")
    finally:
        engine_module.ONLINE_BATCH = batch
    plain = Engine(*tiny_model, online_blend=False, smooth=0, anchor=0).solve_online(ori, acc)
    for i in (0, 1, 3, 16, 17, 20, 31, 32, num - 6, num - 1):
        total, weight, jsum = np.zeros((24, 3, 3)), 0.0, np.zeros((24, 3))
        for j, w in enumerate((5, 4, 3, 2, 1)):
            if i - j < 0:
                break
            p, jt = _direct(eng, ori, acc, i - j)
            total += w * p[0, op.OUTPUT_INDEX + j]
            jsum += w * jt[0, op.OUTPUT_INDEX + j]
            weight += w
        want = gram_schmidt(total / weight)
        assert np.abs(streamed[i] - want).max() < 1e-5, i
        assert np.abs(sol.pose[i] - want).max() < 1e-5, i
        # the joints handed out are the blended pose's own (its forward kinematics), close to the blend
        # of the windows' joints but not the same
        assert np.abs(sol.joints[i] - root_relative_joints(sol.pose[i])).max() < 1e-5, i
        assert np.abs(sol.joints[i] - jsum / weight).max() < 0.05, i
        if i in joints:
            assert np.abs(joints[i] - sol.joints[i]).max() < 1e-5, i
    # frame 0 has one window, so it is that window's output; later frames really are blended
    assert np.abs(sol.pose[0] - plain[0]).max() < 1e-5
    assert np.abs(sol.pose[30] - plain[30]).max() > 1e-4
    # the blend is made of rotations
    rtr = np.einsum("tjki,tjkl->tjil", sol.pose.astype(np.float64), sol.pose.astype(np.float64))
    assert np.abs(rtr - np.eye(3)).max() < 1e-5 and np.linalg.det(sol.pose).min() > 0.999


def test_gram_schmidt_keeps_rotations_and_repairs_a_mean():
    from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix, gram_schmidt

    rng = np.random.default_rng(3)
    r = axis_angle_to_matrix(rng.normal(size=(50, 3)))
    assert np.abs(gram_schmidt(r) - r).max() < 1e-12
    near = axis_angle_to_matrix(rng.normal(size=(50, 3)) * 0.05) @ r
    mean = gram_schmidt((r + near) / 2)
    assert np.abs(np.einsum("tki,tkl->til", mean, mean) - np.eye(3)).max() < 1e-12
    # within the two: its angle to each is below their angle to each other
    def angle(a, b):
        return np.arccos(np.clip((np.trace(np.swapaxes(a, -1, -2) @ b, axis1=-2, axis2=-1) - 1) / 2, -1, 1))
    assert (angle(mean, r) < angle(r, near)).all() and (angle(mean, near) < angle(r, near)).all()


def test_online_differs_from_offline_but_not_wildly(tiny_model):
    eng = Engine(*tiny_model)
    ori, acc = random_take(200, seed=6)
    on, off = eng.solve_online(ori, acc), eng.solve_offline(ori, acc)
    err = mean_angle_deg(on, off)
    assert 0 < err < 30


def test_invalid_samples_are_held_and_flagged(tiny_model):
    eng = Engine(*tiny_model)
    ori, acc = random_take(80, seed=7)
    bad_ori, bad_acc = ori.copy(), acc.copy()
    bad_acc[30, 2] = np.nan
    bad_ori[31, 2] = 5 * np.eye(3)  # not a rotation
    bad_acc[32, 2] = [500.0, 0, 0]  # beyond 16 g
    valid = np.ones((80, 6), bool)
    valid[33, 2] = False
    sol = eng.solve(bad_ori, bad_acc, valid)
    assert np.isfinite(sol.pose).all()
    assert sol.filled[30:34, 2].all() and sol.filled.sum() == 4
    held_ori, held_acc = ori.copy(), acc.copy()
    held_ori[30:34, 2] = ori[29, 2]
    held_acc[30:34, 2] = acc[29, 2]
    expect = eng.solve_offline(held_ori, held_acc)
    assert np.abs(sol.pose - expect).max() < 1e-6
    # the stream holds the same way and gives the same online result
    stream = eng.stream()
    out = [stream.push(bad_ori[t], bad_acc[t], valid[t]) for t in range(80)]
    out = [p for p in out if p is not None] + stream.flush()
    assert np.abs(np.array(out) - eng.solve_online(held_ori, held_acc)).max() < 1e-5


def test_sensor_never_valid_is_an_input_error(tiny_model):
    eng = Engine(*tiny_model)
    ori, acc = random_take(20)
    acc[:, 4] = np.nan
    with pytest.raises(InputError, match="slot 4 \\(head\\)"):
        eng.solve_offline(ori, acc)


def test_stream_waits_for_every_sensor(tiny_model):
    eng = Engine(*tiny_model)
    ori, acc = random_take(20)
    stream = eng.stream()
    valid = np.ones(6, bool)
    valid[1] = False
    assert stream.push(ori[0], acc[0], valid) is None
    assert stream.skipped == 1 and stream.pushed == 0
    # it starts at the next frame; poses are numbered by push() call
    out = [stream.push(ori[t], acc[t]) for t in range(1, 20)]
    assert out[:5] == [None] * 5 and out[5] is not None and stream.last_frame == 19 - 5
    direct = eng.solve_online(ori[1:], acc[1:])
    assert np.abs(out[-1] - direct[13]).max() < 1e-5


def test_joint_output_matches_fk_of_pose(tiny_model):
    eng = Engine(*tiny_model, smooth=0, anchor=0)
    ori, acc = random_take(30)
    sol = eng.solve(ori, acc)
    _, pos = forward_kinematics(sol.pose.astype(np.float64))
    assert np.abs((pos - pos[:, :1]) - sol.joints).max() < 1e-4


@pytest.mark.skipif(not (REPO / "models" / "gaip.onnx").exists(), reason="models/gaip.onnx not shipped yet")
def test_shipped_model_loads_and_verifies():
    eng = Engine()
    ori, acc = random_take(64)
    pose = eng.solve_offline(ori, acc)
    assert pose.shape == (64, 24, 3, 3) and np.isfinite(pose).all()


@pytest.mark.skipif(not (REPO / "models" / "gaip.onnx").exists(), reason="models/gaip.onnx not shipped yet")
def test_shipped_model_chunked_offline_within_a_tenth_of_a_degree():
    """The trained GRUs remember far back: the engine's chunk settings (card or defaults) must keep the
    chunked result of a long take within 0.1 deg mean joint angle of the whole-take result."""
    from gaip_mocap.devtools.commands.bench import motion_frames
    eng = Engine()
    num = 2 * (eng.chunk + 2 * eng.context) + 301
    ori, acc = motion_frames(num)
    assert len(chunk_plan(num, eng.chunk, eng.context)) >= 3
    whole = Engine(chunk=num).solve_offline(ori, acc)
    err = mean_angle_deg(eng.solve_offline(ori, acc), whole)
    assert err < 0.1, err
