"""Batch-bake soak (`python -m gaip_blender soak --batch-bake 200 [--frames 300] [--model M.onnx]`):
N generated takes baked in one headless Blender session (bpy in this process) onto one armature,
then the .blend saved, the way `python -m gaip_blender bake FOLDER` would do it.

Memory: the Actions themselves stay in memory (that is the product), so "bounded" means the rest does
not grow: RSS is sampled after every take and compared with the F-curve keys alive; the printed
figures are RSS after warm-up (first 10 % of the takes), at the end, peak, growth per 1000 keys in the
first and second half (a leak shows as a second-half slope well above the first), and, as a control,
RSS growth per take when each take's Action is removed right after it was baked (--drop-actions).
"""
import resource
import tempfile
import time
from pathlib import Path

import numpy as np


def _rss_mb():
    import os
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20


def generate_takes(folder, n, frames, seed=0):
    """n smooth random six-sensor takes (identity calibration, a few invalid samples each)."""
    from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix, matrix_to_quat
    from gaip_mocap.gaip_blender.skeleton import IMU_NAMES
    from gaip_mocap.gaip_blender.takefile import TakeWriter, identity_calibration

    rng = np.random.default_rng(seed)
    paths = []
    for k in range(n):
        t = np.arange(frames)[:, None, None] / 60.0
        amp, freq = rng.uniform(0.2, 1.0, (1, 6, 3)), rng.uniform(0.2, 1.5, (1, 6, 3))
        phase = rng.uniform(0, 6.3, (1, 6, 3))
        ori = axis_angle_to_matrix(amp * np.sin(2 * np.pi * freq * t + phase))
        acc = 3.0 * np.cos(2 * np.pi * freq * t + phase)
        valid = rng.random((frames, 6)) > 0.002
        p = Path(folder) / f"take_{k:03d}.gtake"
        with TakeWriter(p, 60.0, IMU_NAMES, calibration=identity_calibration(6), fsync_interval=0) as w:
            w.append_many(np.arange(frames) / 60.0, matrix_to_quat(ori), acc, valid)
        paths.append(p)
    return paths


def batch_bake_soak(n=200, frames=300, model=None, drop_actions=False, out=None, progress=print):
    from .bpy_process import import_bpy, load_extension

    bpy = import_bpy()
    ext = load_extension()
    baking = ext.blender.baking
    tmp = tempfile.TemporaryDirectory(prefix="gaip-batch-soak-")
    folder = Path(tmp.name)
    t0 = time.perf_counter()
    (folder / "takes").mkdir()
    paths = generate_takes(folder / "takes", n, frames)
    t_gen = time.perf_counter() - t0
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    engine = baking.get_engine(str(model) if model else None)
    scene = bpy.context.scene
    rss0 = _rss_mb()
    samples = []  # (takes done, keys alive, rss)
    keys_per_take = [0]

    def keys_alive():
        return keys_per_take[0] * (len(bpy.data.actions) if not drop_actions else 0)

    results_all, obj = [], None
    t1 = time.perf_counter()
    for i, p in enumerate(paths):
        results, obj = baking.bake_files(scene, [p], engine, "offline", target=obj if obj else baking.NEW,
                                         set_scene=False)
        r = results[0]
        results_all.append(r)
        if r.ok and not keys_per_take[0]:
            act = bpy.data.actions[r.action]
            keys_per_take[0] = sum(len(fc.keyframe_points) for fc in _fcurves(act))
        if drop_actions and r.ok:
            bpy.data.actions.remove(bpy.data.actions[r.action])
        samples.append((i + 1, keys_alive(), _rss_mb()))
        if (i + 1) % max(1, n // 10) == 0:
            progress(f"  {i + 1}/{n} takes, {len(bpy.data.actions)} Actions, RSS {samples[-1][2]:.0f} MB")
    t_bake = time.perf_counter() - t1
    baked = [r for r in results_all if r.ok]
    blend = Path(out) if out else folder / "batch.blend"
    t2 = time.perf_counter()
    if baked and not drop_actions:
        from gaip_mocap.blender.blend_file import Synced, save_merged
        save_merged(blend, Synced(), scene)
    t_save = time.perf_counter() - t2
    arr = np.array(samples, float)
    warm = max(1, n // 10)
    half = warm + (n - warm) // 2

    def slope(a, b):
        seg = arr[a - 1:b]
        x = seg[:, 1] / 1000.0 if not drop_actions else seg[:, 0]
        return float(np.polyfit(x, seg[:, 2], 1)[0]) if len(seg) > 2 and np.ptp(x) > 0 else 0.0

    res = {
        "takes": n, "frames_per_take": frames, "baked": len(baked), "failed": n - len(baked),
        "keys_per_take": keys_per_take[0], "actions_in_file": 0 if drop_actions else len(bpy.data.actions),
        "generate_s": t_gen, "bake_s": t_bake, "save_s": t_save,
        "frames_per_s": len(baked) * frames / max(t_bake, 1e-9), "seconds_per_take": t_bake / max(1, n),
        "rss_mb": {"before": rss0, "after_warmup": float(arr[warm - 1, 2]), "end": float(arr[-1, 2]),
                   "peak": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024},
        "slope_first_half": slope(warm, half), "slope_second_half": slope(half, n),
        "slope_unit": "MB per take" if drop_actions else "MB per 1000 keys alive",
        "blend_mb": blend.stat().st_size / 1e6 if blend.exists() else None,
        "drop_actions": drop_actions, "model": engine.card.get("version"),
        "errors": [r.error for r in results_all if not r.ok][:5],
    }
    tmp.cleanup()
    return res


def _fcurves(action):
    if hasattr(action, "layers") and len(action.layers):
        for layer in action.layers:
            for strip in layer.strips:
                for bag in strip.channelbags:
                    yield from bag.fcurves
    else:
        yield from action.fcurves


def report(r):
    m = r["rss_mb"]
    return [
        f"batch-bake soak: {r['baked']}/{r['takes']} takes of {r['frames_per_take']} frames baked "
        f"({r['failed']} failed) with model {r['model']}, {r['keys_per_take']} keys per take, "
        f"{r['actions_in_file']} Actions in the file" + (" (each Action removed after baking)" if r["drop_actions"] else ""),
        f"time: generate {r['generate_s']:.1f} s, bake {r['bake_s']:.1f} s ({r['seconds_per_take']:.3f} s per take, "
        f"{r['frames_per_s']:.0f} frames/s), save {r['save_s']:.1f} s"
        + (f", .blend {r['blend_mb']:.1f} MB" if r["blend_mb"] else ""),
        f"memory: RSS before {m['before']:.0f} MB, after warm-up {m['after_warmup']:.0f} MB, end {m['end']:.0f} MB, "
        f"peak {m['peak']:.0f} MB; slope {r['slope_first_half']:.2f} (first half) vs {r['slope_second_half']:.2f} "
        f"(second half) {r['slope_unit']}",
    ] + [f"  error: {e}" for e in r["errors"]]
