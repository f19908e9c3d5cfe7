"""The translation graph in the engine: verified like the pose graph (sha256, I/O contract), named by
the pose card, offline chunks == whole take, live stream == online solve, no translation -> in place
with a note."""
import json
import shutil

import numpy as np
import pytest

from gaip_mocap.gaip_blender import root_motion
from gaip_mocap.gaip_blender.engine import Engine
from gaip_mocap.gaip_blender.errors import ModelError
from gaip_mocap.gaip_blender.fk import root_relative_joints
from gaip_mocap.gaip_blender.translation import NO_TRANSLATION, TranslationModel

from onnx_fixture import random_take, tiny_model, tiny_pair  # noqa: F401

pytest.importorskip("torch")


def test_a_card_without_translation_solves_in_place_and_says_so(tiny_model):  # noqa: F811
    engine = Engine(*tiny_model)
    assert engine.translation is None and NO_TRANSLATION in engine.translation_note
    ori, acc = random_take(90, 1)
    sol = engine.solve(ori, acc)
    assert sol.trans is None and sol.contact is None


def test_the_pose_card_names_its_translation_graph(tiny_pair):  # noqa: F811
    pose, card, translation = tiny_pair
    engine = Engine(pose, card)
    assert engine.translation is not None and engine.translation.path == translation
    assert json.loads(card.read_text())["translation"]["onnx_file"] == "translation.onnx"
    assert Engine(pose, card, translation=False).translation is None


@pytest.mark.parametrize("smooth,anchor", [(0, 0), (1.5, 0), (0, 1.0)])
def test_offline_translation_is_fused_from_the_graph_outputs(tiny_pair, smooth, anchor):  # noqa: F811
    """The translation graph gets the graph's own joints; the fusion runs on them, or with sensor anchoring on
    the anchored pose's joints; a smoothed or anchored pose that is keyed gets its supporting foot planted
    where the fused foot stood (root_motion.planted)."""
    from gaip_mocap.gaip_blender import sensor_anchor
    engine = Engine(*tiny_pair[:2], smooth=smooth, anchor=anchor, mirror=False)   # one pass (mirror: test_mirror_mean)
    ori, acc = random_take(200, 2)
    sol = engine.solve(ori, acc)
    raw = Engine(*tiny_pair[:2], smooth=0, anchor=0, mirror=False).solve(ori, acc, translation=False)
    graph_joints = raw.joints
    fused = graph_joints if not anchor else \
        root_relative_joints(sensor_anchor.anchor(raw.pose, ori.astype(np.float32), anchor)).astype(np.float32)
    assert sol.trans.shape == (200, 3) and sol.contact.shape == (200, 2)
    assert ((sol.contact >= 0) & (sol.contact <= 1)).all()
    tm = engine.translation
    c, v = tm.run(ori[None].astype(np.float32), acc[None].astype(np.float32), graph_joints[None])
    expect = root_motion.take_translation(c[0], v[0], fused, engine.fps, False, tm.low, tm.high,
                                          tm.foot_weight, tm.stride_gain)
    if smooth or anchor:
        assert np.abs(sol.joints - graph_joints).max() > 1e-3
        expect = root_motion.planted(expect, c[0], sol.joints, fused, tm.low, tm.high, tm.foot_weight)
    else:
        assert np.abs(sol.joints - graph_joints).max() == 0
    np.testing.assert_allclose(sol.trans, expect, atol=1e-5)
    assert np.abs(np.diff(sol.trans, axis=0)).max() > 0          # it moves


def test_chunked_offline_translation_matches_the_whole_take(tiny_pair):  # noqa: F811
    whole = Engine(*tiny_pair[:2])
    chunked = Engine(*tiny_pair[:2], chunk=128, context=64, batch=2)
    ori, acc = random_take(700, 3)
    a, b = whole.solve(ori, acc), chunked.solve(ori, acc)
    assert np.abs(a.contact - b.contact).max() < 0.02
    assert np.abs(a.trans - b.trans).max() < 0.05 * max(1.0, np.abs(a.trans).max())


@pytest.mark.parametrize("floor", [False, True])
def test_live_stream_equals_the_online_solve(tiny_pair, floor):  # noqa: F811
    engine = Engine(*tiny_pair[:2])
    ori, acc = random_take(80, 4)
    ori, acc = ori.astype(np.float32), acc.astype(np.float32)
    whole = engine.solve(ori, acc, mode="online", floor=floor).trans
    stream, live = engine.stream(floor=floor), []
    for t in range(len(ori)):
        if stream.push(ori[t], acc[t]) is not None:
            live.append(stream.last_trans)
    stream.flush()
    live += stream.flushed_trans
    np.testing.assert_allclose(np.array(live), whole, atol=1e-5)
    assert engine.stream(translation=False).tracker is None


def test_a_tampered_translation_graph_is_refused(tiny_pair, tmp_path):  # noqa: F811
    folder = tmp_path / "m"
    shutil.copytree(tiny_pair[0].parent, folder)
    tr = folder / "translation.onnx"
    data = bytearray(tr.read_bytes())
    data[-10] ^= 0xFF
    tr.write_bytes(bytes(data))
    with pytest.raises(ModelError, match="sha256"):
        Engine(folder / "pose.onnx")         # a named graph that fails never bakes in place silently


def test_the_pose_graph_is_no_translation_graph(tiny_model, tmp_path):  # noqa: F811
    onnx_path = tmp_path / "t.onnx"
    shutil.copyfile(tiny_model[0], onnx_path)
    shutil.copyfile(tiny_model[1], tmp_path / "t.json")
    with pytest.raises(ModelError, match="graph lacks input 'joints'|contact"):
        TranslationModel(onnx_path)


@pytest.mark.parametrize("fusion", [{"low": 0.9, "high": 0.5}, {"foot_weight": 1.5}, {"stride_gain": 3.0}])
def test_bad_fusion_settings_are_refused(tiny_pair, tmp_path, fusion):  # noqa: F811
    folder = tmp_path / "m"
    shutil.copytree(tiny_pair[0].parent, folder)
    card = folder / "translation.json"
    data = json.loads(card.read_text())
    data["fusion"] = fusion
    card.write_text(json.dumps(data))
    with pytest.raises(ModelError, match="fusion"):
        TranslationModel(folder / "translation.onnx")
