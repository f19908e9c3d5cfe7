"""devtools.model_report: a group's figures are the mean over its own sequences of the split's cell."""
import json

import pytest

from gaip_mocap.devtools import model_report as MR
from gaip_mocap.gaip_blender.errors import InputError


@pytest.fixture
def cache(tmp_path):
    clips = [{"id": f"c{i}", "file": f, "source": src, "subject": subj, "split": split}
             for i, (f, src, subj, split) in enumerate([
                 ("cmu-cc/001/001_01.bvh", "cmu-cc", "cmu:1", "val"),
                 ("hdm05/1/HDM_bd_a.amc", "hdm05", "hdm05:bd", "crosslab"),
                 ("hdm05/1/HDM_bk_a.amc", "hdm05", "hdm05:bk", "crosslab"),
                 ("hdm05/1/HDM_dg_a.amc", "hdm05", "hdm05:dg", "crosslab")])]
    root = tmp_path / "mocap"
    (tmp_path / "cache").mkdir()
    (tmp_path / "cache" / "manifest.json").write_text(json.dumps({"version": 1, "root": str(root), "clips": clips}))
    return tmp_path / "cache", root


def cell(path, root, values):
    per_seq = [{"source": str(root / f), "sip_deg": v, "ang_deg": v / 2, "pos_cm": v / 4, "jitter": v / 8,
                "mesh_cm": None} for f, v in values]
    path.write_text(json.dumps({"metrics": {}, "per_sequence": per_seq}))


def test_groups_map_onto_the_split_cell_and_average_their_own_sequences(cache, tmp_path):
    cache, root = cache
    assert MR.cell_split(cache, "crosslab_select") == "crosslab"
    assert MR.cell_split(cache, "crosslab_report") == "crosslab"
    assert MR.cell_split(cache, "hdm05:bk") == "crosslab" and MR.cell_split(cache, "val") == "val"
    report = MR.split_sources(cache, "crosslab_report")
    assert [p.name for p in report] == ["HDM_bk_a.amc", "HDM_dg_a.amc"]
    path = tmp_path / "cell.json"
    cell(path, root, [("hdm05/1/HDM_bd_a.amc", 40.0), ("hdm05/1/HDM_bk_a.amc", 20.0),
                      ("hdm05/1/HDM_dg_a.amc", 10.0)])
    f = MR.figures(path, report)
    assert f["sip_deg"] == pytest.approx(15.0) and f["jitter"] == pytest.approx(15.0 / 8)
    assert MR.figures(path, MR.split_sources(cache, "crosslab_select"))["ang_deg"] == pytest.approx(20.0)
    # a cell that lacks one of the group's sequences is an error, not a mean over fewer
    cell(path, root, [("hdm05/1/HDM_bk_a.amc", 20.0)])
    with pytest.raises(InputError, match="1 of the group's 2"):
        MR.figures(path, report)
    with pytest.raises(InputError, match="no clips"):
        MR.split_sources(cache, "hdm05:nobody")


def test_a_cell_is_reused_only_when_newer_than_its_model_and_made_with_the_same_blend_and_smoothing(tmp_path):
    import os

    model = tmp_path / "m.onnx"
    model.write_bytes(b"x")
    path = tmp_path / "val_none_online.json"
    path.write_text(json.dumps({"mode": "online", "online_blend": True, "smooth": 1.5, "anchor": 1.0}))
    os.utime(model, (1000, 1000))
    assert MR.reusable(path, model, "online", True, 1.5)
    assert not MR.reusable(path, model, "online", False, 1.5)
    assert not MR.reusable(path, model, "online", True, 0.0)      # another smoothing: recomputed
    path.write_text(json.dumps({"mode": "online", "online_blend": True, "smooth": MR.DEFAULT_SIGMA + 1, "anchor": 1.0}))
    assert not MR.reusable(path, model, "online", True)           # the default is the engine's
    path.write_text(json.dumps({"mode": "online", "online_blend": True, "smooth": MR.DEFAULT_SIGMA, "anchor": 1.0}))
    assert MR.reusable(path, model, "online", True)
    path.write_text(json.dumps({"mode": "online"}))  # written before the blend and smoothing: index 20, raw
    assert MR.reusable(path, model, "online", False, 0.0, anchor=0.0)
    assert not MR.reusable(path, model, "online", True, 0.0, anchor=0.0)
    assert not MR.reusable(path, model, "online", False, 1.5, anchor=0.0)
    off = tmp_path / "val_none_offline.json"
    off.write_text(json.dumps({"mode": "offline"}))
    assert MR.reusable(off, model, "offline", True, 0.0, anchor=0.0, mirror=False)
    assert MR.reusable(off, model, "offline", False, 0.0, anchor=0.0, mirror=False)
    assert not MR.reusable(off, model, "offline", True, 1.5, anchor=0.0, mirror=False)
    assert not MR.reusable(off, model, "offline", True, 0.0, foot_lock=True, anchor=0.0, mirror=False)   # before the lock: none
    assert not MR.reusable(off, model, "offline", True, 0.0, mirror=False)          # written before anchoring: none (0), not 1
    off.write_text(json.dumps({"mode": "offline", "foot_lock": True}))
    assert MR.reusable(off, model, "offline", True, 0.0, foot_lock=True, anchor=0.0, mirror=False)
    assert not MR.reusable(off, model, "offline", True, 0.0, anchor=0.0, mirror=False)                   # the default is off
    off.write_text(json.dumps({"mode": "offline", "anchor": 0.5}))
    assert MR.reusable(off, model, "offline", True, 0.0, anchor=0.5, mirror=False)
    assert not MR.reusable(off, model, "offline", True, 0.0, anchor=1.0, mirror=False)   # another strength: recomputed
    off.write_text(json.dumps({"mode": "offline"}))
    assert not MR.reusable(off, model, "offline", True, 0.0, anchor=0.5)   # written before the mirror: none
    off.write_text(json.dumps({"mode": "offline", "anchor": 0.5, "mirror": True}))
    assert MR.reusable(off, model, "offline", True, 0.0, anchor=0.5)        # the default is on
    assert not MR.reusable(off, model, "offline", True, 0.0, anchor=0.5, mirror=False)
    assert MR.reusable(path, model, "online", False, 0.0, anchor=0.0, mirror=True)   # online cells never mirror
    os.utime(model, None)  # the model is newer than its cells: everything is recomputed
    os.utime(off, (1000, 1000))
    assert not MR.reusable(off, model, "offline", True, 0.0, anchor=0.0, mirror=False)
