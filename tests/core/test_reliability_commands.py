"""The commands fail in one line and never silently: a model whose output is not finite fails `evaluate`,
a skeleton map nested 200,000 levels deep is a one-line error, and a damaged take's reader notes reach
`evaluate`'s JSON. Fixtures are generated here."""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from gaip_mocap.devtools.cli import main
from gaip_mocap.gaip_blender.model_card import write_card
from onnx_fixture import tiny_model  # noqa: F401 (fixture)
from test_evaluate_command import write_gt_take


def nan_model(tiny_model, folder):  # noqa: F811
    """The tiny model with every weight of its input layer NaN, and a card that matches it."""
    import onnx
    from onnx import numpy_helper

    folder.mkdir()
    path = folder / "nan.onnx"
    shutil.copyfile(tiny_model[0], path)
    m = onnx.load(str(path))
    for init in m.graph.initializer:
        arr = numpy_helper.to_array(init)
        if arr.dtype == np.float32 and arr.size > 100:
            init.CopyFrom(numpy_helper.from_array(np.full_like(arr, np.nan), init.name))
    onnx.save(m, str(path))
    write_card(path, version="nan-test")
    return path


def one_line_error(capsys):
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert all("Traceback" not in ln for ln in err)
    return err


def test_a_model_with_non_finite_output_fails_evaluate_naming_the_sequence(tiny_model, tmp_path, capsys):  # noqa: F811
    model = nan_model(tiny_model, tmp_path / "model")
    write_gt_take(tmp_path / "walk.gtake", 60, 1)
    rc = main(["evaluate", "--model", str(model), "--source", str(tmp_path / "walk.gtake")])
    assert rc == 1
    err = one_line_error(capsys)
    assert any("walk.gtake" in ln and "not finite" in ln for ln in err), err


def test_a_skeleton_map_nested_200000_deep_is_one_line(tiny_model, tmp_path, capsys):  # noqa: F811
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 200_000 + "]" * 200_000)
    pytest.importorskip("gaip_mocap.mocap_data.motion")
    from gaip_mocap.gaip_blender.errors import InputError
    from gaip_mocap.mocap_data.motion.maps import load_map

    with pytest.raises(InputError, match="nested too deeply") as info:
        load_map(deep)
    assert "deep.json" in str(info.value)
    bvh = tmp_path / "clip.bvh"
    shutil.copyfile(Path(__file__).parents[1] / "fixtures" / "mocap" / "cmu-daz_salsa_01_short.bvh", bvh)
    rc = main(["evaluate", "--model", str(tiny_model[0]), "--source", str(bvh), "--skeleton-map", str(deep)])
    assert rc == 1
    err = one_line_error(capsys)
    assert any("nested too deeply" in ln and "deep.json" in ln for ln in err), err


def test_a_damaged_takes_notes_reach_the_evaluate_json(tiny_model, tmp_path, capsys):  # noqa: F811
    from gaip_mocap.gaip_blender.takefile import read_take

    take = tmp_path / "hurt.gtake"
    write_gt_take(take, 240, 3)
    t = read_take(take)
    data = bytearray(take.read_bytes())
    rng = np.random.default_rng(0)
    for pos in rng.integers(t.data_offset + 200, len(data) - 200, size=5):  # 5 flipped bits in the records
        data[pos] ^= 1 << int(rng.integers(8))
    take.write_bytes(bytes(data))
    out = tmp_path / "res.json"
    rc = main(["evaluate", "--model", str(tiny_model[0]), "--source", str(take), "--json", str(out)])
    assert rc == 0
    seq = json.loads(out.read_text())["per_sequence"][0]
    assert any("damaged record" in n for n in seq["notes"]), seq.get("notes")
    assert seq["frames"] == 240  # the damaged records are missing frames at their times, not a shorter take
