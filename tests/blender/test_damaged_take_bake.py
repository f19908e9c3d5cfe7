"""A take with flipped bits bakes with every surviving frame at its recorded time.

Checked geometrically: the damaged and the undamaged take are baked online (each output frame depends on
its 20 + 5 frame window only) onto two armatures; at every frame whose window lost no record, the joint
positions Blender evaluates are the same for both. The bake summary names the damage."""
import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from blender_support import world_heads  # noqa: E402
from onnx_fixture import tiny_model, write_random_take  # noqa: E402,F401

from gaip_mocap.gaip_blender.importers import load_imu_file  # noqa: E402
from gaip_mocap.gaip_blender.online_protocol import FUTURE, PAST  # noqa: E402
from gaip_mocap.gaip_blender.takefile import read_take  # noqa: E402

pytestmark = pytest.mark.blender


def flip_bits(src, dst, count, seed):
    data = bytearray(src.read_bytes())
    start = read_take(src).data_offset
    rng = np.random.default_rng(seed)
    for pos in rng.choice(np.arange(start + 64, len(data) - 64), size=count, replace=False):
        data[pos] ^= 1 << int(rng.integers(8))
    dst.write_bytes(bytes(data))
    return dst


@pytest.mark.parametrize("bits", [1, 5, 50])
def test_surviving_frames_bake_at_their_times(extension, empty_scene, tiny_model, tmp_path, bits):  # noqa: F811
    baking = extension.blender.baking
    clean = write_random_take(tmp_path / "clean.gtake", 600, 7)
    damaged = flip_bits(clean, tmp_path / "damaged.gtake", bits, seed=bits)
    rec = load_imu_file(damaged)
    lost = rec.missing_frames | ~rec.valid.all(axis=1)
    assert lost.any() and len(rec.acc) == 600  # damage costs frames at their times, not the take's length

    engine = baking.get_engine(str(tiny_model[0]))
    res_clean, arm_clean = baking.bake_files(empty_scene, [clean], engine, "online")
    res_damaged, arm_damaged = baking.bake_files(empty_scene, [damaged], engine, "online")
    assert res_clean[0].ok and res_damaged[0].ok and res_damaged[0].frames == res_clean[0].frames == 600
    line = baking.summary_lines(res_damaged)[0]
    assert "damaged record" in line, line

    # frames whose online window (PAST before, FUTURE after) holds no lost frame
    window = np.convolve(lost.astype(int), np.ones(PAST + FUTURE + 1, int), mode="full")[FUTURE:FUTURE + 600]
    intact = np.flatnonzero(window == 0)
    assert 0 < len(intact) < 600
    names = extension.blender.armature.ArmatureMap(arm_clean).names
    after = intact[intact > np.flatnonzero(lost)[0]]  # a shift of the keys would break these
    for f in np.unique(np.concatenate([intact[:: max(1, len(intact) // 25)], after[:10], after[-10:]])):
        frame = int(f) + baking.FRAME_START
        a = world_heads(arm_clean, names, frame)
        b = world_heads(arm_damaged, names, frame)
        assert np.abs(a - b).max() < 1e-5, (frame, np.abs(a - b).max())
    assert len(after)
