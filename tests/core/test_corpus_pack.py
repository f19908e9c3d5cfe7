"""Corpus pack: a cache carried as poses and root translations, and rebuilt from them (on analytic motion);
and the device training script run end to end on the CPU from such a pack."""
import io
import json
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from gaip_mocap.gaip_blender import rotations as R
from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.mocap_data.corpus import ARRAYS, build_corpus, load_clip, read_manifest
from gaip_mocap.mocap_data.corpus_pack import pack, unpack

ROOT = Path(__file__).resolve().parents[2]
FILES = ["cmu-cc/001/001_01.bvh", "cmu-cc/002/002_03.bvh", "cmu-cc/002/002_04.bvh", "cmu-daz/salsa/01.bvh",
         "hdm05/1/HDM_bd_walk_001_120.amc", "hdm05/1/HDM_dg_walk_013_120.amc"]


def _motion(path):
    seed, frames = map(int, Path(path).read_text().split())
    rng = np.random.default_rng(seed)
    t = np.arange(frames)[:, None, None] / 60.0
    aa = rng.uniform(0, 0.6, (1, 24, 3)) * np.sin(2 * np.pi * rng.uniform(0.3, 2, (1, 24, 3)) * t
                                                 + rng.uniform(0, 6, (1, 24, 3)))
    trans = np.concatenate([0.2 * np.sin(t[:, 0]), 0.9 + 0.05 * np.cos(3 * t[:, 0]), 1.1 * t[:, 0]], axis=1)
    return SimpleNamespace(local_rots=R.axis_angle_to_matrix(aa), trans=trans, fps=60.0, name="m", subject="",
                           licence="")


def _cache(tmp_path, mirror=False, frames=150):
    root = tmp_path / "mocap"
    for i, rel in enumerate(FILES):
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(f"{i} {frames + 11 * i}")
    out = tmp_path / "cache"
    build_corpus(root, out, mirror=mirror, loader=_motion, lister=lambda r: [p for p in Path(r).rglob("*") if p.is_file()],
                 stream=io.StringIO())
    return out


def test_pack_unpack_rebuilds_the_cache(tmp_path):
    cache = _cache(tmp_path, mirror=True)
    res = pack(cache, tmp_path / "p.npz")
    original = read_manifest(cache)
    kept = [e for e in original["clips"] if not e.get("mirrored")]
    assert res["clips"] == len(kept) == len(FILES) and res["frames"] == sum(e["frames"] for e in kept)
    assert res["max_acc_diff"] < 5e-3 and res["max_ori_diff"] < 1e-5
    manifest = unpack(tmp_path / "p.npz", tmp_path / "again")
    assert manifest["unpacked_from"]["built"] == original["built"] and manifest["mirror"] is False
    assert [e["id"] for e in read_manifest(tmp_path / "again")["clips"]] == [e["id"] for e in kept]
    for entry in kept:
        a, b = load_clip(cache, entry), load_clip(tmp_path / "again", entry)
        for k in ARRAYS:
            assert a[k].shape == b[k].shape and a[k].dtype == b[k].dtype
        assert np.abs(a["pose"] - b["pose"]).max() < 1e-6 and np.array_equal(a["trans"], b["trans"])
        assert np.abs(a["ori"] - b["ori"]).max() < 1e-5 and np.abs(a["joints"] - b["joints"]).max() < 1e-5
        # the synthesised acceleration is a second difference: float32 rounding of the pose moves it most
        assert np.abs(a["acc"] - b["acc"]).max() < 5e-3 < np.abs(a["acc"]).max()


def test_unpack_never_overwrites_a_cache_and_names_bad_packs(tmp_path):
    cache = _cache(tmp_path)
    pack(cache, tmp_path / "p.npz")
    before = (cache / "manifest.json").read_text()
    with pytest.raises(InputError, match="already there") as err:
        unpack(tmp_path / "p.npz", cache)
    assert "manifest.json" in str(err.value) and (cache / "manifest.json").read_text() == before
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(InputError, match="not a corpus pack") as err:
        unpack(tmp_path / "other.npz", tmp_path / "o")
    assert "other.npz" in str(err.value)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(InputError, match="unreadable corpus pack") as err:
        unpack(tmp_path / "junk.npz", tmp_path / "j")
    assert "junk.npz" in str(err.value)


def test_pack_refuses_an_empty_cache(tmp_path):
    (tmp_path / "c" / "clips").mkdir(parents=True)
    (tmp_path / "c" / "manifest.json").write_text(json.dumps({"version": 1, "clips": []}))
    with pytest.raises(InputError, match="no clips"):
        pack(tmp_path / "c", tmp_path / "p.npz")


def test_device_train_script_trains_from_a_pack_on_the_cpu(tmp_path):
    """scripts/device_train.sh as the device tool runs it: no cache, only the pack; the run's state and logs
    land in $OUT."""
    pack(_cache(tmp_path, frames=200), tmp_path / "p.npz")
    name = f"device_train_test_{os.getpid()}"
    cfg = json.loads((ROOT / "models" / "configs" / "tiny.json").read_text())
    cfg["name"] = name
    cfg["data"].update({"cache": str(tmp_path / "unpacked"), "train_split": "train", "val_split": "val"})
    cfg["train"]["pretrain_steps"], cfg["train"]["joint_steps"] = 2, 2
    (tmp_path / "cfg.json").write_text(json.dumps(cfg))
    env = {**os.environ, "OUT": str(tmp_path / "out"), "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}
    try:
        run = subprocess.run(["bash", "scripts/device_train.sh", str(tmp_path / "cfg.json"), str(tmp_path / "p.npz")],
                             cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    finally:
        import shutil
        shutil.rmtree(ROOT / "runs" / name, ignore_errors=True)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    out = tmp_path / "out"
    assert (tmp_path / "unpacked" / "manifest.json").is_file()
    assert {"last.pt", "train.csv", "run.json", "train.log", "device.txt"} <= {p.name for p in out.iterdir()}
    import torch
    state = torch.load(out / "last.pt", map_location="cpu", weights_only=False)
    assert state["step"] == 4 and state["cfg"]["name"] == name
    assert "GPU none" in (out / "device.txt").read_text()
