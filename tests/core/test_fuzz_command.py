"""The long-run fuzzer's machinery (`python -m gaip_blender fuzz`): coverage guidance grows a corpus,
a planted bug is found, saved as a regression fixture with its note, and the run exits non-zero."""
import random
import types

from gaip_mocap.devtools.commands import fuzz
from gaip_mocap.devtools import fuzz_targets
from gaip_mocap.devtools.fuzz_targets import Target
from gaip_mocap.gaip_blender.errors import InputError


def _planted_parser(data, workdir):
    """Rejects inputs without a header politely; 'crashes' on one specific byte after it."""
    if not data.startswith(b"HDR"):
        raise InputError("no header", path="x")
    if b"\x7f" in data[3:8]:
        raise KeyError("planted bug")


def test_fuzzer_finds_saves_and_reports_a_planted_bug(tmp_path, monkeypatch, capsys):
    planted = Target("planted", ".bin", False, lambda: [b"HDR" + b"a" * 12], _planted_parser)
    monkeypatch.setitem(fuzz_targets.TARGETS, "planted", planted)
    r = fuzz.fuzz_target("planted", 1.5, random.Random(1), tmp_path)
    assert r["iterations"] > 50
    assert any(sig.startswith("KeyError") for sig in r["findings"])
    args = types.SimpleNamespace(target="planted", seconds=1.0, seed=1, save_dir=tmp_path / "found", no_save=False,
                                 no_coverage=False, slow=2.0)
    assert fuzz.run(args) == 1
    out = capsys.readouterr().out
    assert "FINDING KeyError" in out and "iterations" in out
    saved = sorted((tmp_path / "found" / "planted").iterdir())
    data = [p for p in saved if p.suffix == ".bin"]
    assert data and all(p.with_name(p.name + ".txt").exists() for p in data)
    assert planted.check(data[0].read_bytes(), tmp_path)[0].startswith("KeyError")


def test_coverage_tracer_sees_product_lines(tmp_path):
    r = fuzz.fuzz_target("gaip_line", 0.3, random.Random(0), tmp_path)
    assert r["covered"] > 30 and r["coverable"] >= r["covered"] and not r["findings"]


def test_unknown_target_is_refused(capsys):
    args = types.SimpleNamespace(target="nope", seconds=1, seed=0, save_dir=None, no_save=True, no_coverage=True,
                                 slow=2.0)
    assert fuzz.run(args) == 2
