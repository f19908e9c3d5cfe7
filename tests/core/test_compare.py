"""models.compare end to end on a synthetic corpus cache: two variants (tiny GAIP, tiny DIP-like) under
a few-second wall-clock budget -> docs-style results file with the paper-style tables, charts, resume."""
import json
import re

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from gaip_mocap.models import compare  # noqa: E402
from gaip_mocap.models.data import synthetic_clips, write_synthetic_cache  # noqa: E402

BUDGET_MIN = 0.05   # 3 s of training per variant
CELL = re.compile(r"^\**(\d+\.\d\d) \(± (\d+\.\d\d)\)\**$")


def _cache(root):
    cache = write_synthetic_cache(root / "cache", n_train=3, n_val=2, frames=200, seed=0)
    manifest = json.loads((cache / "manifest.json").read_text())
    for clip in synthetic_clips(2, 200, 7):      # a third split standing in for HDM05
        np.savez(cache / "clips" / f"{clip['id']}.npz",
                 **{k: clip[k] for k in ("ori", "acc", "pose", "trans", "joints")})
        manifest["clips"].append({"id": clip["id"], "file": f"synthetic/{clip['id']}", "source": "synthetic",
                                  "subject": "syn7", "split": "crosslab", "frames": 200, "minutes": 200 / 3600,
                                  "licence": "CC0", "fps": 60.0})
    (cache / "manifest.json").write_text(json.dumps(manifest))
    return cache


def _configs(root):
    tiny = json.loads(open("models/configs/tiny.json").read())
    out = root / "configs"
    out.mkdir()
    gaip = {**tiny, "name": "compare_gaip"}
    dip = json.loads(json.dumps(tiny))
    dip["name"] = "compare_dip"
    dip["model"].update(arch="dip", rnn="lstm", use_sgc=False)
    dip["train"].update(pretrain_steps=0, use_adv=False, use_pos_loss=False)
    for cfg in (gaip, dip):
        cfg["data"]["cache"] = str(root / "cache")
        (out / f"{cfg['name']}.json").write_text(json.dumps(cfg))
    return out


def _table(md, title):
    """{(split, metric): {label: (mean, std)}} of one markdown table under '## title'."""
    block = md.split(f"## {title}\n", 1)[1].split("\n## ", 1)[0]
    rows = [r for r in block.strip().splitlines() if r.startswith("|")]
    labels = [c.strip() for c in rows[0].strip("|").split("|")][2:]
    out, split = {}, None
    for row in rows[2:]:
        cells = [c.strip() for c in row.strip("|").split("|")]
        split = cells[0] or split
        vals = [CELL.match(c) for c in cells[2:]]
        assert all(vals), row
        out[(split, cells[1])] = {lab: (float(m[1]), float(m[2])) for lab, m in zip(labels, vals)}
    return out


def test_compare_trains_evaluates_and_writes_tables(tmp_path, capsys):
    cache, cfg_dir = _cache(tmp_path), _configs(tmp_path)
    out, runs = tmp_path / "docs" / "results.md", tmp_path / "runs"
    argv = ["--budget-min", str(BUDGET_MIN), "--parallel", "2", "--variants", "gaip,dip",
            "--config-dir", str(cfg_dir), "--cache", str(cache), "--runs", str(runs), "--out", str(out)]
    assert compare.main(argv) == 0
    md = out.read_text()

    offline = _table(md, "Table 3 — offline, GAIP vs peers")
    online = _table(md, "Table 4 — online, GAIP vs peers")
    metrics = ["SIP Err (deg)", "Ang Err (deg)", "Pos Err (cm)", "Jitter (100 m/s^3)"]
    assert set(offline) == {(s, m) for s in ("val", "crosslab") for m in metrics}
    assert set(online) == set(offline)
    for table, mode in ((offline, "offline"), (online, "online")):
        for short, label in (("gaip", "GAIP"), ("dip", "DIP-like")):
            ev = json.loads((runs / short / "eval.json").read_text())["results"]
            for split in ("val", "crosslab"):
                for key, name in zip(("sip_deg", "ang_deg", "pos_cm", "jitter"), metrics):
                    mean, std = table[(split, name)][label]
                    assert mean == pytest.approx(ev[split][mode][key]["mean"], abs=0.006)
                    assert std == pytest.approx(ev[split][mode][key]["std"], abs=0.006)
                    assert mean > 0
    assert "GAIP" in _table(md, "Table 5 — offline ablations")[("val", "Pos Err (cm)")]
    for metric in ("sip", "ang", "pos", "jitter"):
        assert (out.parent / f"results_{metric}.png").read_bytes()[:4] == b"\x89PNG"

    states = {s: json.loads((runs / s / "compare.json").read_text()) for s in ("gaip", "dip")}
    for st in states.values():
        assert st["status"] == "trained" and st["steps"] > 0
        assert BUDGET_MIN * 60 <= st["train_s"] < BUDGET_MIN * 60 + 20    # stopped by the budget
    assert 0 < states["gaip"]["pretrain_steps"] < states["gaip"]["steps"]  # both phases ran
    assert states["dip"]["pretrain_steps"] == 0

    capsys.readouterr()
    assert compare.main(argv) == 0        # resumable: same config + budget + data -> not retrained
    assert "already trained" in capsys.readouterr().out
    again = {s: json.loads((runs / s / "compare.json").read_text()) for s in ("gaip", "dip")}
    assert again == states
