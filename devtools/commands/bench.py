"""Benchmark the engine and the keyframing against their baselines, and a 10-minute bake end to end.

  python -m gaip_blender bench [--json OUT] [--model MODEL.onnx] [--quick]

Prints each figure next to its baseline with the ratio (single-threaded engine and PyTorch):
  1. offline: engine frames/s (chunked, batched) vs the same weights in PyTorch run the paper's way
     (the whole sequence through the bidirectional network at once); for context (printed, not in
     the JSON) also PyTorch at the paper's width (models/configs/paper.json, hidden 256, untrained);
  2. online: per-frame latency p50/p99 of engine.stream().push vs PyTorch evaluating the 26-frame
     window for every frame;
  3. keys/s of blender.keyframing.write_pose_action vs pose_bone.keyframe_insert (the baseline is
     timed on fewer frames: it only gets slower as curves grow, so its rate is flattering);
  4. seconds to import, infer (offline) and key a 10-minute take (36k frames at 60 fps) in Blender.
(3) and (4) run bpy in this process. PyTorch (only imported here, from models/) loads the checkpoint
named in the model card when it is there and reproduces the ONNX output; otherwise the torch module is
built from the card's config (models/configs/cpu.json without a model) and exported in the same run,
and the engine figures are measured on that export, so both sides always run identical weights.
Input motion: the example take, played forwards and backwards to the needed length. The engine's offline
solve mirrors by default (gaip_blender.mirror_mean: the take and its mirror image through the graph, then
their mean), so (1) is the engine as shipped against one PyTorch pass, and the JSON adds
offline_single_pass_fps, the same engine with the mirror mean off (the same graph work as PyTorch's).
JSON (--json): offline_fps, offline_ref_fps, online_p50_ms, online_p99_ms, online_ref_p99_ms,
keys_per_s, keys_ref_per_s, bake_10min_s. Root translation: when the model has a translation graph
(gaip_blender.translation), the online latency (2) and the 10-minute bake (4) include it (a push runs
both graphs and the fusion; the bake keys the root's location too), and the JSON adds translation (1 or
0), offline_translation_fps (engine.solve with translation, the bake's call), online_pose_only_p99_ms
(the same stream without translation) and bake_10min_translation (1 when the bake keyed the estimate).
Output smoothing (gaip_blender.output_smoothing) is on in every figure, as the engine's default; its
share of a push is measured stream against stream, the engine's against the same engine with smooth=0,
pushed alternately frame by frame so both see the same machine load: JSON online_smoothed_p50_ms,
online_smoothed_p99_ms, online_unsmoothed_p50_ms, online_unsmoothed_p99_ms. The foot lock
(gaip_blender.foot_lock, on with translation) likewise: online_locked_p50_ms, online_locked_p99_ms,
online_unlocked_p50_ms, online_unlocked_p99_ms. Sensor anchoring (gaip_blender.sensor_anchor, on by
default) likewise: online_anchored_p50_ms, online_anchored_p99_ms, online_unanchored_p50_ms,
online_unanchored_p99_ms. Online stride scaling (gaip_blender.stride_stream, when the translation card sets
fusion.zupt_online) likewise, against the same translation model with it off: online_stride_p50_ms,
online_stride_p99_ms, online_unstrided_p50_ms, online_unstrided_p99_ms. Step leveling (gaip_blender.step_level,
when the card sets fusion.level_strength) likewise: online_leveled_p50_ms, online_leveled_p99_ms,
online_unleveled_p50_ms, online_unleveled_p99_ms.
"""
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from gaip_mocap.mocap_data.bench_input import motion_frames

ROOT = Path(__file__).resolve().parents[2]
TARGETS = {"online_p99_ms": 2.0, "offline_ratio": 10.0, "bake_10min_s": 15.0}


def add_arguments(parser):
    parser.add_argument("--json", type=Path, default=None, metavar="OUT", help="write the figures as JSON")
    parser.add_argument("--model", type=Path, default=None, help="ONNX model, card beside it (default: shipped)")
    parser.add_argument("--quick", action="store_true", help="fewer frames everywhere (a smoke run, noisy figures)")


# -- the two sides: engine and PyTorch with identical weights -------------------------------------
def load_sides(model_path, workdir, log):
    """(engine, torch graph, note). See the module docstring for how the weights are matched."""
    import torch

    from gaip_mocap.gaip_blender.engine import Engine
    from gaip_mocap.gaip_blender.errors import ModelError
    from gaip_mocap.gaip_blender.model_card import DEFAULT_MODEL
    from gaip_mocap.models.export import export_onnx, load_checkpoint
    from gaip_mocap.models.inference_graph import InferenceGraph
    from gaip_mocap.models.regressor import build_model

    torch.set_num_threads(1)
    path = Path(model_path) if model_path else DEFAULT_MODEL
    engine, cfg = None, None
    if path.is_file():
        engine = Engine(path, threads=1)
        training = engine.card.get("training") or {}
        ckpt = training.get("checkpoint")
        cfg = (training.get("config") or {}).get("model")
        if ckpt and (ROOT / ckpt).is_file():
            graph, _ = load_checkpoint(ROOT / ckpt)
            diff = _parity(engine, graph)
            if diff < 1e-3:
                return engine, graph, f"{path.name} {engine.card.get('version')} and its checkpoint {ckpt} " \
                                      f"(parity {diff:.1e})"
            log(f"checkpoint {ckpt} does not reproduce {path.name} (max diff {diff:.2e}): exporting the config")
        else:
            log(f"checkpoint of {path.name} not found ({ckpt}): building the torch module from its config")
    else:
        log(f"NO SHIPPED MODEL YET ({path} missing): benchmarking an untrained model of "
            f"models/configs/cpu.json's size")
    if cfg is None:
        cfg = json.loads((ROOT / "models" / "configs" / "cpu.json").read_text())["model"]
    torch.manual_seed(0)
    graph = InferenceGraph(build_model(cfg)).eval()
    onnx_path = export_onnx(graph, Path(workdir) / "bench.onnx", lean=True)  # as models.export ships it
    from gaip_mocap.gaip_blender.model_card import write_card
    write_card(onnx_path, version="bench-export")
    shipped = engine.translation.path if engine is not None and engine.translation is not None else False
    engine_b = Engine(onnx_path, threads=1, translation=shipped)  # the shipped translation graph on top
    if engine is not None:
        engine_b.chunk, engine_b.context, engine_b.batch = engine.chunk, engine.context, engine.batch
    diff = _parity(engine_b, graph)
    if diff > 1e-3:
        raise ModelError(f"bench export does not reproduce its torch module (max diff {diff:.2e})")
    return engine_b, graph, f"config {cfg} exported in this run (parity {diff:.1e}; untrained weights, same " \
                            "architecture and width)"


def _parity(engine, graph):
    import torch
    ori, acc = motion_frames(64)
    with torch.no_grad():
        tp, _ = graph(torch.from_numpy(ori[None]), torch.from_numpy(acc[None]))
    ep, _ = engine.run_windows(ori[None], acc[None])
    return float(np.abs(tp.numpy() - ep).max())


# -- 1, 2: engine vs PyTorch ------------------------------------------------------------------------
def best_of(fn, reps):
    best = np.inf
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def bench_offline(engine, graph, frames, rounds):
    """Best time of each side over `rounds` alternating rounds (engine twice, PyTorch once a round),
    so that both sides sample the same stretches of a shared machine's load. -> (engine frames/s as
    configured, PyTorch frames/s, engine frames/s with one pass: without the mirror mean, the same graph
    work as PyTorch's, or None when the engine does not mirror)."""
    import torch
    ori, acc = motion_frames(frames)
    o, a = torch.from_numpy(ori[None]), torch.from_numpy(acc[None])
    engine.solve_offline(ori[:600], acc[:600])
    mirror = engine.mirror
    t_engine = t_torch = t_single = np.inf
    with torch.no_grad():
        graph(o[:, :200], a[:, :200])
        for _ in range(rounds):
            t_engine = min(t_engine, best_of(lambda: engine.solve_offline(ori, acc), 2))
            t_torch = min(t_torch, best_of(lambda: graph(o, a), 1))
            if mirror:
                engine.mirror = False
                try:
                    t_single = min(t_single, best_of(lambda: engine.solve_offline(ori, acc), 2))
                finally:
                    engine.mirror = True
    return frames / t_engine, frames / t_torch, (frames / t_single if mirror else None)


def paper_width_fps(frames):
    """Context only (not in the JSON): PyTorch offline frames/s of the paper's width
    (models/configs/paper.json, hidden 256, untrained), the design docs/references.md#reference-speed measured."""
    import torch
    from gaip_mocap.models.inference_graph import InferenceGraph
    from gaip_mocap.models.regressor import build_model
    cfg = json.loads((ROOT / "models" / "configs" / "paper.json").read_text())["model"]
    graph = InferenceGraph(build_model(cfg)).eval()
    ori, acc = motion_frames(frames)
    o, a = torch.from_numpy(ori[None]), torch.from_numpy(acc[None])
    with torch.no_grad():
        graph(o[:, :200], a[:, :200])
        return frames / best_of(lambda: graph(o, a), 1), cfg.get("hidden")


def offline_translation_fps(engine, frames, rounds):
    """Frames/s of engine.solve offline with the root translation (None without a translation model)."""
    if engine.translation is None:
        return None
    ori, acc = motion_frames(frames)
    engine.solve(ori[:600], acc[:600])
    return frames / min(best_of(lambda: engine.solve(ori, acc), 2) for _ in range(rounds))


def pose_only_p99(engine, frames):
    """Online p99 (ms) of the stream without translation (context for the translation's share)."""
    ori, acc = motion_frames(frames + 100)
    stream = engine.stream(translation=False)
    for t in range(100):
        stream.push(ori[t], acc[t])
    lat = np.empty(frames)
    for k in range(frames):
        t = time.perf_counter()
        stream.push(ori[100 + k], acc[100 + k])
        lat[k] = time.perf_counter() - t
    return float(np.percentile(lat, 99) * 1e3)


def setting_share(engine, frames, **setting):
    """(p50, p99 of the engine's stream, p50, p99 of the same engine with `setting`) in ms, pushed
    alternately (the same frames, the same load)."""
    import copy
    raw = copy.copy(engine)  # shares the verified sessions; only the setting differs
    for name, value in setting.items():
        setattr(raw, name, value)
    ori, acc = motion_frames(frames + 100)
    streams = [engine.stream(), raw.stream()]
    for t in range(100):
        for s in streams:
            s.push(ori[t], acc[t])
    lat = np.empty((2, frames))
    for k in range(frames):
        for i, s in enumerate(streams[::1 if k % 2 else -1]):  # alternate who goes first
            t = time.perf_counter()
            s.push(ori[100 + k], acc[100 + k])
            lat[i if k % 2 else 1 - i, k] = time.perf_counter() - t
    ms = 1e3
    return tuple(float(np.percentile(lat[i], q) * ms) for i in (0, 1) for q in (50, 99))


def _translation_with(tm, **settings):
    """The same translation model (its session shared) with other fusion settings."""
    import copy
    other = copy.copy(tm)
    for name, value in settings.items():
        setattr(other, name, value)
    return other


def bench_online(engine, graph, frames, ref_frames):
    import torch
    from gaip_mocap.gaip_blender import online_protocol as op
    ori, acc = motion_frames(frames + 100)
    stream = engine.stream()
    for t in range(100):  # warm-up, and the window fills
        stream.push(ori[t], acc[t])
    lat, cpu = np.empty(frames), np.empty(frames)
    for k in range(frames):
        c, t = time.thread_time(), time.perf_counter()
        stream.push(ori[100 + k], acc[100 + k])
        lat[k], cpu[k] = time.perf_counter() - t, time.thread_time() - c
    o, a = torch.from_numpy(ori), torch.from_numpy(acc)
    ref = np.empty(ref_frames)
    with torch.no_grad():
        for k in range(ref_frames + 10):
            i = 40 + k
            t = time.perf_counter()
            graph(o[None, i - op.PAST:i + op.FUTURE + 1], a[None, i - op.PAST:i + op.FUTURE + 1])[0][0, op.OUTPUT_INDEX]
            if k >= 10:
                ref[k - 10] = time.perf_counter() - t
    ms = 1e3
    return (np.percentile(lat, 50) * ms, np.percentile(lat, 99) * ms,
            np.percentile(ref, 50) * ms, np.percentile(ref, 99) * ms, np.percentile(cpu, 99) * ms)


# -- 3, 4: Blender ---------------------------------------------------------------------------------
def bench_keys(bpy, ext, frames, ref_frames):
    from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix
    arm = ext.blender.armature
    scene = bpy.context.scene
    obj = arm.build_smpl_armature(scene.collection, "BenchKeys", "smpl")
    amap = arm.ArmatureMap(obj)
    local = axis_angle_to_matrix(np.random.default_rng(0).normal(scale=0.5, size=(frames, 24, 3)))
    quats, _ = amap.convert(local)
    frame_nums = 1 + np.arange(frames, dtype=float)
    t = time.perf_counter()
    ext.blender.keyframing.write_pose_action(obj, "bench_keys", quats, frame_nums)
    keys_per_s = frames * 24 * 4 / (time.perf_counter() - t)

    ref = arm.build_smpl_armature(scene.collection, "BenchKeysRef", "smpl")
    bones = [ref.pose.bones[n] for n in amap.names]
    t = time.perf_counter()
    for f in range(ref_frames):
        for pb, name in zip(bones, amap.names):
            pb.rotation_quaternion = quats[name][f]
            pb.keyframe_insert("rotation_quaternion", frame=f + 1)
    keys_ref_per_s = ref_frames * 24 * 4 / (time.perf_counter() - t)
    return keys_per_s, keys_ref_per_s


def bench_bake(bpy, ext, engine, workdir, frames):
    from gaip_mocap.gaip_blender.rotations import matrix_to_quat
    from gaip_mocap.gaip_blender.skeleton import IMU_NAMES
    from gaip_mocap.gaip_blender.takefile import TakeWriter, identity_calibration
    ori, acc = motion_frames(frames)
    path = Path(workdir) / "ten_minutes.gtake"
    with TakeWriter(path, 60.0, IMU_NAMES, calibration=identity_calibration(6), fsync_interval=0) as w:
        w.append_many(np.arange(frames) / 60.0, matrix_to_quat(ori.astype(np.float64)), acc)
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    baking = ext.blender.baking
    t = time.perf_counter()
    results, _ = baking.bake_files(bpy.context.scene, [path], engine, "offline", baking.NEW)
    total = time.perf_counter() - t
    if not results[0].ok:
        raise RuntimeError(results[0].error)
    return total, {**results[0].timings, "translation": results[0].translation}


def load_average():
    try:
        import os
        return ", ".join(f"{v:.1f}" for v in os.getloadavg())
    except (OSError, AttributeError):
        return "n/a"


# -- report ----------------------------------------------------------------------------------------
def line(label, value, unit, ref, ref_label, higher_is_better=True, target=None):
    ratio = value / ref if higher_is_better else ref / value
    tgt = f"  [target {target}]" if target else ""
    return f"{label:<34} {value:>12,.2f} {unit:<9} vs {ref_label} {ref:>12,.2f}  -> {ratio:6.1f}x{tgt}"


def run(args):
    from ..bpy_process import import_bpy, load_extension
    bpy = import_bpy()  # before torch: both bring native libraries, Blender's first
    ext = load_extension()
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    quick = args.quick
    log = lambda msg: print(f"[bench] {msg}", flush=True)  # noqa: E731
    with tempfile.TemporaryDirectory(prefix="gaip-bench-") as tmp:
        log(f"load average before: {load_average()} (figures on a shared machine vary with it)")
        engine, graph, note = load_sides(args.model, tmp, log)
        log(f"weights: {note}")
        log(f"engine: onnxruntime 1 thread, chunk {engine.chunk} + context {engine.context}, batch {engine.batch}")
        off, off_ref, off_single = bench_offline(engine, graph, 1800 if quick else 3600, 2 if quick else 4)
        paper = None if quick else paper_width_fps(3600)
        p50, p99, ref50, ref99, cpu99 = bench_online(engine, graph, 300 if quick else 3000, 40 if quick else 300)
        tr_fps = offline_translation_fps(engine, 1800 if quick else 3600, 2 if quick else 3)
        pose_p99 = pose_only_p99(engine, 300 if quick else 3000) if engine.translation is not None else None
        smooth = setting_share(engine, 300 if quick else 3000, smooth=0.0) if engine.smooth else None
        locked = setting_share(engine, 300 if quick else 3000, foot_lock=False) \
            if engine.translation is not None and engine.foot_lock else None
        anchored = setting_share(engine, 300 if quick else 3000, anchor=0.0) if engine.anchor else None
        tm = engine.translation
        strided = setting_share(engine, 300 if quick else 3000, translation=_translation_with(tm, zupt_online=False)) \
            if tm is not None and tm.zupt_online else None
        leveled = setting_share(engine, 300 if quick else 3000, translation=_translation_with(tm, level_strength=0.0)) \
            if tm is not None and tm.level_strength else None
        keys, keys_ref = bench_keys(bpy, ext, 600 if quick else 3600, 20 if quick else 600)
        bake_frames = 3600 if quick else 36000
        bake_s, parts = bench_bake(bpy, ext, engine, tmp, bake_frames)
    res = {"offline_fps": off, "offline_ref_fps": off_ref, "online_p50_ms": p50, "online_p99_ms": p99,
           "online_ref_p99_ms": ref99, "keys_per_s": keys, "keys_ref_per_s": keys_ref,
           "bake_10min_s": bake_s if not quick else bake_s * 36000 / bake_frames,
           "translation": 1.0 if engine.translation is not None else 0.0,
           "bake_10min_translation": 1.0 if parts.get("translation") == "on" else 0.0}
    if off_single is not None:
        res["offline_single_pass_fps"] = off_single
    if tr_fps is not None:
        res["offline_translation_fps"], res["online_pose_only_p99_ms"] = tr_fps, pose_p99
    # each setting's share of a push, stream against stream: (p50, p99 on, p50, p99 off), JSON names, printed words
    shares = [(smooth, "smoothed", "unsmoothed", "output smoothing, pushed in turn",
               f"smoothed (sigma {engine.smooth:g})"),
              (locked, "locked", "unlocked", "foot lock, pushed in turn", "locked"),
              (anchored, "anchored", "unanchored", "sensor anchoring, pushed in turn",
               f"anchored (strength {engine.anchor:g})"),
              (strided, "stride", "unstrided", "online stride scaling, in turn", "scaled"),
              (leveled, "leveled", "unleveled", "step leveling, in turn", "leveled")]
    for share, with_it, without, _, _ in shares:
        if share is not None:
            res.update(zip((f"online_{with_it}_p50_ms", f"online_{with_it}_p99_ms", f"online_{without}_p50_ms",
                            f"online_{without}_p99_ms"), share))
    print()
    print(line("1. offline, frames/s", off, "", off_ref, "PyTorch", target=f">= {TARGETS['offline_ratio']:g}x"))
    if off_single is not None:
        print(line("   one pass (mirror mean off)", off_single, "", off_ref, "PyTorch"))
        print(f"{'   (the engine as shipped':<34} mirrors offline: two passes of the graph and their mean, "
              f"gaip_blender.mirror_mean; PyTorch runs one)")
    if paper is not None:
        print(line(f"   (context) vs paper width h{paper[1]}", off, "", paper[0], "PyTorch"))
    print(line("2. online p50, ms/frame", p50, "", ref50, "PyTorch", higher_is_better=False))
    print(line("   online p99, ms/frame", p99, "", ref99, "PyTorch", higher_is_better=False,
               target=f"<= {TARGETS['online_p99_ms']:g} ms"))
    print(f"{'   (context) online p99 CPU time':<34} {cpu99:>12,.2f} ms/frame: this thread's CPU time, i.e. "
          f"without the waits for a core (load average {load_average()})")
    if tr_fps is not None:
        print(f"{'   online with root translation':<34} p99 {p99:.2f} ms = pose + translation graph + fusion "
              f"(pose only: p99 {pose_p99:.2f} ms)")
        print(f"{'   offline with root translation':<34} {tr_fps:>12,.2f} frames/s (engine.solve, as a bake runs it)")
    for share, _, _, label, words in shares:
        if share is not None:
            print(f"{'   ' + label:<34} p50 {share[0]:.2f} / p99 {share[1]:.2f} ms {words}, "
                  f"p50 {share[2]:.2f} / p99 {share[3]:.2f} ms without")
    if tr_fps is None:
        print(f"   (no translation model: {engine.translation_note})")
    print(line("3. keys/s", keys, "", keys_ref, "keyframe_insert"))
    extrap = " (extrapolated from 1 min, --quick)" if quick else ""
    print(f"{'4. 10-minute take baked, s':<34} {res['bake_10min_s']:>12,.2f}{extrap}  (import {parts['import']:.2f}, "
          f"infer {parts['solve']:.2f}, key {parts['key']:.2f}; rest: armature, scene; root "
          f"{parts.get('translation') or 'off'})  "
          f"[target <= {TARGETS['bake_10min_s']:g} s]")
    misses = []
    if p99 > TARGETS["online_p99_ms"]:
        misses.append(f"online p99 {p99:.2f} ms > {TARGETS['online_p99_ms']:g} ms")
    if off / off_ref < TARGETS["offline_ratio"]:
        single = "" if off_single is None else \
            f" (two passes, the mirror mean; one pass {off_single / off_ref:.1f}x)"
        misses.append(f"offline {off / off_ref:.1f}x < {TARGETS['offline_ratio']:g}x PyTorch{single}")
    if res["bake_10min_s"] > TARGETS["bake_10min_s"]:
        misses.append(f"10-minute bake {res['bake_10min_s']:.1f} s > {TARGETS['bake_10min_s']:g} s")
    print("targets: " + ("all met" if not misses else "MISSED: " + "; ".join(misses)))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({k: float(v) for k, v in res.items()}, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0
