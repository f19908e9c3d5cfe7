"""`retarget-check` gives a verdict: anatomy fails a mis-twisted retarget, nothing compared is
"not measured" (never a pass), no flexing frame is "no frames to judge", and FAIL exits 1."""
import json
from pathlib import Path

import pytest

from gaip_mocap.devtools.cli import main
from gaip_mocap.mocap_data.motion import load_map, read_source

import rig_conventions as rc

FIX = Path(__file__).resolve().parents[1] / "fixtures" / "mocap"
DAZ = FIX / "cmu-daz_salsa_01_short.bvh"


def _studio(tmp_path, rest):
    """A game rig whose bones lie along +x, 6 channels, no T-pose frame, 30 fps (the issue's file)."""
    conv = rc.CONVENTIONS[-1]
    base = rc.from_source(read_source(DAZ))
    (tmp_path / "clips").mkdir()
    rc.write_bvh(conv.make(base), tmp_path / "clips" / "take.bvh")
    rc.write_bvh(conv.make_bind(base), tmp_path / "bind.bvh")
    doc = {"format": "gaip-skeleton-map", "version": 1, "name": "studio",
           "joints": rc.game_map(load_map("cmu-daz").joints), "rest": rest}
    (tmp_path / "map.json").write_text(json.dumps(doc), encoding="utf-8")
    return tmp_path / "clips", tmp_path / "map.json"


def test_synthesised_rest_that_twists_elbows_fails(tmp_path, capsys):
    clips, smap = _studio(tmp_path, "auto")
    rc_ = main(["retarget-check", "--root", str(clips), "--skeleton-map", str(smap), "--json", str(tmp_path / "r.json")])
    out = capsys.readouterr().out
    assert rc_ == 1 and "overall FAIL" in out
    assert "anatomy FAIL" in out and "take.bvh" in out and '"tpose_file"' in out
    assert "elbow flexion (>30 deg) about SMPL y" in out and "FAIL (needs median >= 0.8)" in out
    doc = json.loads((tmp_path / "r.json").read_text())
    assert doc["overall"] == "FAIL" and doc["clips"][0]["anatomy"]["elbow"]["verdict"] == "FAIL"
    assert doc["tables"]["ALL"]["anatomy"]["knee"]["verdict"] == "ok"


def test_the_hint_makes_it_pass(tmp_path, capsys):
    clips, smap = _studio(tmp_path, {"tpose_file": "../bind.bvh"})
    (tmp_path / "maps").mkdir()
    moved = tmp_path / "maps" / "map.json"   # tpose_file is relative to the map's folder
    smap.rename(moved)
    assert main(["retarget-check", "--root", str(clips), "--skeleton-map", str(moved)]) == 0
    out = capsys.readouterr().out
    assert "overall PASS" in out and "reference pose: 1 file" in out


def test_nothing_compared_is_not_measured(tmp_path, capsys):
    """Three frames of all-zero channels: no twist to agree with, no knee or elbow flexing."""
    text = DAZ.read_text(encoding="latin-1")
    head, _, motion = text.partition("MOTION")
    n = len(motion.strip().splitlines()[2].split())
    clip = tmp_path / "rest.bvh"
    clip.write_text(f"{head}MOTION\nFrames: 3\nFrame Time: 0.0166667\n" + f"{' '.join(['0'] * n)}\n" * 3,
                    encoding="latin-1")
    assert main(["retarget-check", "--root", str(clip)]) == 1
    out = capsys.readouterr().out
    assert "twist forearm" in out and "not measured (the source twists 0.0 deg" in out
    assert "knee flexion (>30 deg) about SMPL x: no frames to judge" in out
    assert "failing: twist forearm not measured" in out and "overall FAIL" in out
    assert "anatomy FAIL" not in out   # nothing judged is not a failure


@pytest.mark.parametrize("header", ["0.0333333", "0.033333"])
def test_rounded_frame_time_still_compares_every_frame(tmp_path, capsys, header):
    """A 30 fps header written as 0.033333 used to line up only frame 0 with the 60 fps output."""
    conv = next(c for c in rc.CONVENTIONS if c.name == "30 fps")
    rig = conv.make(rc.from_source(read_source(DAZ)))
    text = rc.bvh_text(rig).replace(f"Frame Time: {1 / 30:.8f}", f"Frame Time: {header}")
    clip = tmp_path / "take.bvh"
    clip.write_text(text, encoding="latin-1")
    main(["retarget-check", "--root", str(clip), "--json", str(tmp_path / "r.json")])
    doc = json.loads((tmp_path / "r.json").read_text())
    assert doc["clips"][0]["frames"] >= rig.motion.num_frames - 1
