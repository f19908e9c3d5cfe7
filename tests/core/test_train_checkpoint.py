"""Resumable training on a fresh machine: the copy of the resumable state that --checkpoint keeps (meant
for the repository, models/checkpoints/) brings a stopped run back to the same weights as an
uninterrupted one, with best.pt and the logs, after the run folder is gone."""
import shutil

import pytest

torch = pytest.importorskip("torch")

from gaip_mocap.models.train import main, repo_checkpoint_path  # noqa: E402

TINY = ["--config", "models/configs/tiny.json", "--synthetic", "3"]


def test_resume_from_the_repository_copy_after_the_run_folder_is_lost(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    copy_a, copy_b = tmp_path / "repo" / "a.pt", tmp_path / "repo" / "b.pt"
    assert main([*TINY, "--out", str(a), "--checkpoint", str(copy_a)]) == 0
    assert main([*TINY, "--out", str(b), "--checkpoint", str(copy_b), "--steps", "9"]) == 0
    stopped = torch.load(copy_b, weights_only=False)
    assert stopped["step"] == 9 and stopped["logs"]["train.csv"].startswith("step,")
    shutil.rmtree(b)                                   # a fresh machine: only the repository copy is left
    assert main([*TINY, "--out", str(b), "--checkpoint", str(copy_b), "--resume"]) == 0
    wa = torch.load(a / "last.pt", weights_only=False)
    wb = torch.load(b / "last.pt", weights_only=False)
    assert wa["step"] == wb["step"] == 14
    for k in wa["model"]:
        assert torch.equal(wa["model"][k], wb["model"][k]), k
    assert torch.load(copy_b, weights_only=False)["step"] == 14
    # the best weights and the logs came back with the copy
    best_a, best_b = torch.load(a / "best.pt", weights_only=False), torch.load(b / "best.pt", weights_only=False)
    assert best_a["step"] == best_b["step"]
    for k in best_a["model"]:
        assert torch.equal(best_a["model"][k], best_b["model"][k]), k
    rows = (b / "train.csv").read_text().splitlines()[1:]
    steps = [int(r.split(",")[0]) for r in rows]
    assert steps == sorted(set(steps)) and steps[0] < 9 < steps[-1]    # rows before and after the stop


def test_resume_without_any_checkpoint_fails(tmp_path):
    with pytest.raises(SystemExit):
        main([*TINY, "--out", str(tmp_path / "x"), "--checkpoint", str(tmp_path / "none.pt"), "--resume"])
    with pytest.raises(SystemExit):
        main([*TINY, "--out", str(tmp_path / "x"), "--resume", "--fresh"])


def test_copy_of_another_config_is_refused(tmp_path):
    import json
    copy = tmp_path / "c.pt"
    assert main([*TINY, "--out", str(tmp_path / "a"), "--checkpoint", str(copy), "--steps", "3"]) == 0
    other = tmp_path / "other.json"
    other.write_text(json.dumps({**json.loads(open("models/configs/tiny.json").read()), "name": "other"}))
    with pytest.raises(SystemExit, match="checkpoint of 'tiny'"):
        main(["--config", str(other), "--synthetic", "3", "--out", str(tmp_path / "b"), "--checkpoint", str(copy)])


def test_default_copy_path():
    cfg = {"name": "cpu48p_aug", "train": {"checkpoint": True}}
    assert str(repo_checkpoint_path(cfg)) == "models/checkpoints/cpu48p_aug.pt"
    assert repo_checkpoint_path({"name": "x", "train": {}}) is None
    assert str(repo_checkpoint_path({"name": "x", "train": {}}, "elsewhere.pt")) == "elsewhere.pt"
