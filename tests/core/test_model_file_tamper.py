"""A truncated or altered .onnx, or one whose hash does not match its card, is refused with a
ModelError that names the file and says what to do, and is never half-run: on a hash mismatch
onnxruntime never even opens the file, and no refused model ever gets an InferenceSession.run call.

Uses the tiny exported model of tests/onnx_fixture.py (same I/O contract as models/gaip.onnx).
"""
import json
import shutil

import numpy as np
import pytest

from gaip_mocap.gaip_blender.engine import Engine
from gaip_mocap.gaip_blender.errors import ModelError
from gaip_mocap.gaip_blender.model_card import sha256_file
from onnx_fixture import random_take, tiny_model  # noqa: F401 (fixture)


@pytest.fixture()
def model(tiny_model, tmp_path):
    onnx_path, card_path = tiny_model
    dst = tmp_path / "m.onnx"
    shutil.copy(onnx_path, dst)
    shutil.copy(card_path, tmp_path / "m.json")
    return dst, tmp_path / "m.json"


@pytest.fixture()
def ort_calls(monkeypatch):
    """Counts onnxruntime sessions opened and run() calls made while the test runs."""
    import onnxruntime as ort

    calls = {"open": 0, "run": 0}
    real_init, real_run = ort.InferenceSession.__init__, ort.InferenceSession.run

    def init(self, *a, **k):
        calls["open"] += 1
        return real_init(self, *a, **k)

    def run(self, *a, **k):
        calls["run"] += 1
        return real_run(self, *a, **k)

    monkeypatch.setattr(ort.InferenceSession, "__init__", init)
    monkeypatch.setattr(ort.InferenceSession, "run", run)
    return calls


def refused(onnx_path, card_path, calls, match=None):
    with pytest.raises(ModelError) as info:
        Engine(onnx_path, card_path)
    msg = str(info.value)
    assert str(onnx_path) in msg or str(card_path) in msg, msg
    assert "export" in msg or "Update" in msg, f"no advice in: {msg}"
    if match:
        assert match in msg, msg
    assert calls["run"] == 0
    return msg


def recard(onnx_path, card_path):
    card = json.loads(card_path.read_text())
    card["sha256"] = sha256_file(onnx_path)
    card_path.write_text(json.dumps(card))


def test_untampered_model_runs(model, ort_calls):
    eng = Engine(*model)
    ori, acc = random_take(20)
    assert eng.solve_offline(ori, acc).shape == (20, 24, 3, 3)
    assert ort_calls["open"] == 1 and ort_calls["run"] >= 1


@pytest.mark.parametrize("fraction", [0.0, 0.01, 0.1, 0.25, 0.5, 0.75, 0.9, 0.999])
def test_truncated_model_is_refused_by_its_hash_before_onnxruntime_opens_it(model, ort_calls, fraction):
    onnx_path, card_path = model
    data = onnx_path.read_bytes()
    onnx_path.write_bytes(data[:int(len(data) * fraction)])
    refused(onnx_path, card_path, ort_calls, match="sha256")
    assert ort_calls["open"] == 0


@pytest.mark.parametrize("fraction", [0.01, 0.1, 0.5, 0.9, 0.999])
def test_truncated_model_with_a_matching_card_is_refused_unrun(model, ort_calls, fraction):
    """An export that died half-way but got a card anyway: onnxruntime or the spec check refuses it."""
    onnx_path, card_path = model
    data = onnx_path.read_bytes()
    onnx_path.write_bytes(data[:int(len(data) * fraction)])
    recard(onnx_path, card_path)
    refused(onnx_path, card_path, ort_calls)


def test_every_altered_byte_is_caught_by_the_hash(model, ort_calls):
    onnx_path, card_path = model
    original = onnx_path.read_bytes()
    rng = np.random.default_rng(0)
    for pos in rng.choice(len(original), size=20, replace=False):
        data = bytearray(original)
        data[pos] ^= int(rng.integers(1, 256))
        onnx_path.write_bytes(bytes(data))
        refused(onnx_path, card_path, ort_calls, match="sha256")
    assert ort_calls["open"] == 0
    onnx_path.write_bytes(original + b"\0")  # appended garbage, too
    refused(onnx_path, card_path, ort_calls, match="sha256")


def _edit_graph(onnx_path, edit):
    import onnx

    m = onnx.load(str(onnx_path))
    edit(m.graph)
    onnx.save(m, str(onnx_path))


def _rename_output(g):
    g.output[1].name = "positions"
    for node in g.node:
        node.output[:] = ["positions" if o == "joints" else o for o in node.output]


def _seventeen_sensors(g):
    g.input[0].type.tensor_type.shape.dim[2].dim_value = 17


def _double_input(g):
    g.input[1].type.tensor_type.elem_type = 11  # DOUBLE


@pytest.mark.parametrize("edit,match", [(_rename_output, "does not match"), (_seventeen_sensors, "does not match"),
                                        (_double_input, None)])
def test_altered_graph_contract_with_a_matching_hash_is_refused_unrun(model, ort_calls, edit, match):
    """The graph was re-saved with another I/O contract and only the card's sha256 was updated
    (a float64 input is already refused by onnxruntime's type check, the others by the spec check)."""
    onnx_path, card_path = model
    _edit_graph(onnx_path, edit)
    recard(onnx_path, card_path)
    refused(onnx_path, card_path, ort_calls, match=match)


def test_altered_graph_with_a_rewritten_card_is_refused_by_the_engine_contract(model, ort_calls):
    """Even a card written from the altered graph itself does not get a 17-sensor model run."""
    from gaip_mocap.gaip_blender.model_card import write_card

    onnx_path, card_path = model
    _edit_graph(onnx_path, _seventeen_sensors)
    try:
        write_card(onnx_path, card_path, version="tampered")
    except ModelError:
        return  # onnxruntime itself refuses the edited graph: refused, unrun
    ort_calls["run"] = 0
    refused(onnx_path, card_path, ort_calls, match="engine needs")


@pytest.mark.parametrize("fraction", [0.0, 0.3, 0.6, 0.95])
def test_truncated_card_is_refused(model, ort_calls, fraction):
    onnx_path, card_path = model
    text = card_path.read_text()
    card_path.write_text(text[:int(len(text) * fraction)])
    refused(onnx_path, card_path, ort_calls)
    assert ort_calls["open"] == 0


@pytest.mark.parametrize("key,value", [
    ("sha256", None), ("sha256", 42), ("sha256", ""), ("card_version", "1"), ("inputs", ["ori", "acc"]),
    ("outputs", None), ("inputs", {"ori": "float32"}), ("outputs", {"pose": {"shape": "B,T"}}),
])
def test_odd_card_values_are_refused_with_a_message(model, ort_calls, key, value):
    onnx_path, card_path = model
    card = json.loads(card_path.read_text())
    card[key] = value
    card_path.write_text(json.dumps(card))
    refused(onnx_path, card_path, ort_calls)


def test_missing_card_and_missing_model(model, ort_calls):
    onnx_path, card_path = model
    card_path.unlink()
    refused(onnx_path, card_path, ort_calls, match="not found")
    onnx_path.unlink()
    refused(onnx_path, card_path, ort_calls, match="not found")
    assert ort_calls["open"] == 0
