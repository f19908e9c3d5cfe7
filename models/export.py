"""Export a trained checkpoint to ONNX and write its model card.

    python -m models.export --checkpoint runs/cpu/best.pt --out models/gaip.onnx
                            [--card models/gaip.json] [--cache DIR] [--no-metrics] [--torch-graph]

A GRU cascade (the GAIP model) is written as the lean graph of models/lean_onnx_graph.py (same function and
weights, ~80 instead of ~240 nodes: about 1.7x faster online); --torch-graph, or any other
architecture, uses torch.onnx.export of models/graph.InferenceGraph.

The card (models/gaip.json) holds the I/O spec, the training data manifest (minutes, subjects,
licences), the training command/config/commit, validation metrics offline and online (computed with
onnxruntime on the exported file), the parity check torch vs onnxruntime, and the sha256 of the file.
"""
import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from gaip_mocap.gaip_blender.online_blend import WEIGHTS as ONLINE_BLEND_WEIGHTS

from .data import read_manifest
from .inference_graph import InferenceGraph
from .onnx_run import ort_session, ort_speed, random_inputs  # noqa: F401 (part of this module's API)
from .regressor import build_model

OPSET = 17
CONFIGS = Path(__file__).resolve().parent / "configs"
IO_SPEC = {
    "inputs": {
        "ori": {"dtype": "float32", "shape": ["B", "T", 6, 3, 3],
                "meaning": "calibrated global sensor orientations (rotation matrices), SMPL world frame "
                           "(+x left, +y up, +z forward), TransPose order"},
        "acc": {"dtype": "float32", "shape": ["B", "T", 6, 3],
                "meaning": "free accelerations (gravity removed) in m/s^2, SMPL world frame"},
    },
    "outputs": {
        "pose": {"dtype": "float32", "shape": ["B", "T", 24, 3, 3],
                 "meaning": "SMPL local joint rotations; root = pelvis sensor orientation; ignored "
                            "joints [0,7,8,10,11,20,21,22,23] except the root are identity"},
        "joints": {"dtype": "float32", "shape": ["B", "T", 24, 3],
                   "meaning": "joint positions in metres relative to the pelvis (pelvis at 0), "
                              "world-oriented: FK of pose with the neutral SMPL offsets"},
    },
    "sensor_order": ["left_forearm", "right_forearm", "left_lower_leg", "right_lower_leg", "head",
                     "pelvis"],
    "fps": 60,
    "normalisation": "inside the graph (paper eq. 5-6): R_i' = R_root^T R_i, a_i' = R_root^T (a_i - "
                     "a_root) for the five non-root sensors; the pelvis node keeps R_root and "
                     "R_root^T a_root. Feed raw calibrated data; do not normalise outside.",
    "online_protocol": {"past": 20, "future": 5, "window": 26, "output_index": 20,
                        "blend_weights": ONLINE_BLEND_WEIGHTS.tolist(),
                        "blend": "the engine's online output of frame t is the weighted mean of the windows "
                                 "read at t, t-1, ..., t-4 (each holds t at index 20 + j), rotations by "
                                 "Gram-Schmidt; gaip_blender/online_blend.py"},
    "opset": OPSET,
}


def load_checkpoint(path):
    st = torch.load(path, map_location="cpu", weights_only=False)
    model = build_model(st["cfg"]["model"])
    model.load_state_dict(st["model"])
    model.eval()
    return InferenceGraph(model).eval(), st


def export_onnx(graph, out_path, lean=False):
    """Write graph (an InferenceGraph) to out_path; lean=True: models/lean_onnx_graph.py when it supports the
    regressor. Returns the path."""
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    from . import lean_onnx_graph as lean_graph
    if lean and lean_graph.supports(graph.regressor):
        import onnx
        onnx.save(lean_graph.build_model(graph.regressor, OPSET), str(out_path))
        return out_path
    ori = torch.eye(3).expand(2, 30, 6, 3, 3).contiguous()
    acc = torch.zeros(2, 30, 6, 3)
    dyn = {0: "B", 1: "T"}
    with torch.no_grad():
        torch.onnx.export(graph, (ori, acc), str(out_path), input_names=["ori", "acc"],
                          output_names=["pose", "joints"], opset_version=OPSET,
                          dynamic_axes={"ori": dyn, "acc": dyn, "pose": dyn, "joints": dyn},
                          dynamo=False)
    return out_path


def sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def parent_record(path):
    """What a fine-tune started from (train.init_prune_from): the checkpoint, its training command,
    steps and wall time (run.json and the checkpoint beside it), so the card holds the whole recipe."""
    path = Path(path)
    run_json = path.parent / "run.json"
    run = json.loads(run_json.read_text()) if run_json.exists() else {}
    rec = {"checkpoint": str(path), "command": run.get("command"), "git_commit": run.get("git_commit"),
           "narrowed_by": "models/prune.py"}
    if path.is_file():
        st = torch.load(path, map_location="cpu", weights_only=False)
        rec.update(steps=st.get("step"), wall_time_min=round(st.get("elapsed_s", 0) / 60, 1),
                   hidden=st["cfg"]["model"].get("hidden"))
    return rec


def init_record(path, depth=0):
    """What a fine-tune started from (train.init_from): the checkpoint, the config and command that made
    it (models/configs/<name>.json), its data and augmentation, and, in turn, what it started from; for a
    model recovered from a shipped .onnx by models/recover.py, which one (version, sha256) and how to
    remake it."""
    rec = {"checkpoint": str(path)}
    if Path(path).is_file():
        st = torch.load(path, map_location="cpu", weights_only=False)
        src = st.get("recovered_from")
        cfg = st.get("cfg") or {}
        if src:
            rec.update(recovered_from={k: src.get(k) for k in ("onnx", "version", "sha256")},
                       command=f"python -m models.recover --onnx {src.get('onnx')} --out {path}")
        elif cfg.get("name") and (CONFIGS / f"{cfg['name']}.json").is_file():
            rec.update(config_path=f"models/configs/{cfg['name']}.json",
                       command=f"python -m models.train --config models/configs/{cfg['name']}.json --fresh",
                       train_split=cfg.get("data", {}).get("train_split"), augment=cfg.get("augment"),
                       wall_time_min=round(st.get("elapsed_s", 0) / 60, 1))
        rec.update(steps=st.get("step"), hidden=cfg.get("model", {}).get("hidden"))
        parent = cfg.get("train", {}).get("init_from")
        if parent and not src and depth < 8:
            rec["starts_from"] = init_record(parent, depth + 1)
    return rec


def trained_on(cfg, split, cache):
    """Whether any clip of `split` (a split, subject id or selection group) was in the run's training
    data (train_split names splits, subjects or groups: mocap_data.corpus.in_selection)."""
    from gaip_mocap.mocap_data.corpus import selected
    clips = read_manifest(cache)["clips"]
    trained = {c["id"] for c in selected(clips, cfg["data"].get("train_split", "train"))}
    return any(c["id"] in trained for c in selected(clips, split))


def parity(graph, sess, ori, acc):
    with torch.no_grad():
        tp, tj = graph(torch.from_numpy(ori), torch.from_numpy(acc))
    op, oj = sess.run(None, {"ori": ori, "acc": acc})
    return float(max(np.abs(tp.numpy() - op).max(), np.abs(tj.numpy() - oj).max()))


def real_inputs(cache, split, frames=300):
    """The first frames of the first validation clip, as a batch of one (parity on real motion)."""
    from .data import read_cache
    clip = read_cache(cache, split)[0]
    return clip["ori"][None, :frames].astype(np.float32), clip["acc"][None, :frames].astype(np.float32)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m models.export", description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--out", default="models/gaip.onnx")
    ap.add_argument("--card", help="model card path (default: <out>.json beside the .onnx)")
    ap.add_argument("--cache", help="corpus cache for the validation metrics (default: config's)")
    ap.add_argument("--version", default="1.0.0", help="model version written into the card")
    ap.add_argument("--no-metrics", action="store_true", help="skip validation metrics (tests)")
    ap.add_argument("--card-only", action="store_true",
                    help="keep the existing --out file (no re-export): check its parity with the "
                         "checkpoint and rewrite its card")
    ap.add_argument("--torch-graph", action="store_true",
                    help="export with torch.onnx.export instead of the lean graph (models/lean_onnx_graph.py)")
    ap.add_argument("--inference", metavar="CHUNK,CONTEXT,BATCH",
                    help="offline chunk geometry for the engine, written to the card's inference block "
                         "(default: none, the engine's defaults; choose it with python -m models.chunk_sweep)")
    args = ap.parse_args(argv)
    inference = None
    if args.inference:
        try:
            chunk, context, batch = (int(v) for v in args.inference.split(","))
        except ValueError:
            raise SystemExit(f"--inference {args.inference!r}: expected three integers CHUNK,CONTEXT,BATCH") from None
        if chunk < 1 or context < 0 or batch < 1:
            raise SystemExit(f"--inference {args.inference!r}: chunk and batch must be >= 1, context >= 0")
        inference = {"chunk": chunk, "context": context, "batch": batch}

    from gaip_mocap.gaip_blender.model_card import write_card
    torch.set_num_threads(2)
    graph, st = load_checkpoint(args.checkpoint)
    if args.card_only:
        out = Path(args.out)
        if not out.is_file():
            raise SystemExit(f"{out}: no exported model to write a card for")
    else:
        out = export_onnx(graph, args.out, lean=not args.torch_graph)
    import onnx
    producer = onnx.load(str(out), load_external_data=False).producer_name
    sess = ort_session(out)
    rng = np.random.default_rng(0)
    par = {"random": parity(graph, sess, *random_inputs(rng, 2, 64)),
           "random_batch1": parity(graph, sess, *random_inputs(rng, 1, 26))}
    if max(par.values()) > 1e-4:
        raise SystemExit(f"{out} does not reproduce {args.checkpoint}: parity {par} (max abs diff > 1e-4)")
    card_path = Path(args.card) if args.card else out.with_suffix(".json")
    run_json = Path(args.checkpoint).parent / "run.json"
    run = json.loads(run_json.read_text()) if run_json.exists() else {}
    cfg = st["cfg"]
    extra = {
        "description": "GAIP regressor (Skeleton-Aware Graph-Based Adversarial Networks for Human Pose "
                       "Estimation from Sparse IMUs), trained here; models/README.md",
        "bytes": out.stat().st_size,
        "io": IO_SPEC,
        "command": run.get("command"), "commit": run.get("git_commit"),
        "training": {"command": run.get("command"), "config": cfg, "config_path": run.get("config_path"),
                     "git_commit": run.get("git_commit"), "steps": st["step"],
                     "wall_time_min": round(st["elapsed_s"] / 60, 1), "checkpoint": str(args.checkpoint),
                     "torch": torch.__version__, "threads": cfg.get("threads")},
        "export": {"command": "python -m models.export " + " ".join(argv if argv is not None else sys.argv[1:]),
                   "parity_max_abs_diff": par,
                   "graph": "models/lean_onnx_graph.py" if producer == "models.lean_onnx_graph" else "torch.onnx.export"},
    }
    parent = cfg["train"].get("init_prune_from")
    if parent:                                     # a fine-tune of a narrowed model: how to remake its start
        extra["training"]["starts_from"] = parent_record(parent)
    elif cfg["train"].get("init_from"):            # a fine-tune of a checkpoint (e.g. a recovered shipped model)
        extra["training"]["starts_from"] = init_record(cfg["train"]["init_from"])
    if inference is not None:
        extra["inference"] = inference
    if args.card_only and card_path.is_file():      # keep the record of the command that wrote the .onnx
        old = json.loads(card_path.read_text()).get("export", {})
        extra["export"]["onnx_written_by"] = old.get("onnx_written_by", old.get("command"))
    if card_path.is_file() and json.loads(card_path.read_text()).get("translation"):
        # the translation graph this card names stays named (models/translation_export.py links it)
        extra["translation"] = json.loads(card_path.read_text())["translation"]
    write_card(out, card_path, version=args.version, name="gaip", fps=IO_SPEC["fps"], **extra)
    if not args.no_metrics:
        from .evaluate import evaluate, manifest_summary
        cache = args.cache or cfg["data"]["cache"]
        split = cfg["data"].get("val_split", "val")
        snapshot = Path(args.checkpoint).parent            # the manifest the run trained on
        extra["training"]["data"] = manifest_summary(snapshot if (snapshot / "manifest.json").exists() else cache)
        extra["training"]["data"]["cache"] = str(cache)
        par["real"] = parity(graph, sess, *real_inputs(cache, split))
        t0 = time.time()
        extra["metrics"] = evaluate(out, card_path, cache, split)
        extra["metrics"]["seconds"] = round(time.time() - t0, 1)
        if "crosslab" in extra["training"]["data"]["splits"]:    # another lab (HDM05)
            extra["metrics_crosslab"] = evaluate(out, card_path, cache, "crosslab")
            extra["metrics_crosslab"]["trained_on"] = trained_on(cfg, "crosslab", cache)
        extra["speed"] = {**ort_speed(out), "threads": 1, "onnxruntime": __import__("onnxruntime").__version__,
                          "load_average_1min": round(__import__("os").getloadavg()[0], 2),
                          "note": "online = one 26-frame window, batch 1; offline = one 3600-frame sequence; "
                                  "measured at export on a shared 2-core machine (see load_average)"}
        write_card(out, card_path, version=args.version, name="gaip", fps=IO_SPEC["fps"], **extra)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB, sha256 {sha256(out)[:12]}...) and {card_path}")
    print(f"parity torch vs onnxruntime (max abs diff): {par}")
    if "metrics" in extra:
        def brief(m):
            return {mode: {k: round(v["mean"], 2) for k, v in m[mode].items() if v}
                    for mode in ("offline", "online")}
        print(json.dumps({"val": brief(extra["metrics"]), "crosslab": brief(extra.get("metrics_crosslab"))
                          if "metrics_crosslab" in extra else None, "speed": extra["speed"]}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
