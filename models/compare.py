"""GAIP beside its peers and its ablations, trained the same way, scored by the same evaluator.

    python -m models.compare --budget-min M [--parallel 2] [--out docs/results.md] [--runs runs/compare]
                             [--variants gaip,dip,...] [--cache DIR] [--splits val crosslab]

Every variant (models/configs/compare_*.json: GAIP, V1 no s-GC, V2 no L_adv, V3 no L_pos, Uni,
TransPose-like, DIP-like) is trained by `python -m models.train` on the same corpus cache and splits
with the same wall-clock budget (train.budget_s: the schedule follows time), `--parallel` runs at a
time with one thread each. Each best.pt is exported to ONNX with the shipped I/O contract and scored
through gaip_blender.engine + mocap_data.metrics (models.evaluate.evaluate_clips) offline and online
on every split in --splits (val = validation subjects, crosslab = HDM05). The report (tables like the
paper's Tables 3-5, per-variant training figures) goes to --out, a bar chart per metric beside it.

Resumable: a variant whose run folder holds a finished training with the same config, budget and
data is not trained again; an interrupted one resumes from its last.pt; an evaluation is redone only
when the model file or the evaluated data changed.
"""
import argparse
import hashlib
import json
import os
import shlex
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from .train import apply_overrides, load_config

CONFIG_DIR = Path(__file__).parent / "configs"
# (short name, label, config file, role): peers go into Tables 3/4, ablations into Table 5,
# investigations (GAIP with one change that differs between it and a peer) into their own table.
VARIANTS = [
    ("gaip", "GAIP", "compare_gaip.json", "both"),
    ("v1", "GAIP-V1 (w/o s-GC)", "compare_v1_no_sgc.json", "ablation"),
    ("v2", "GAIP-V2 (w/o L_adv)", "compare_v2_no_adv.json", "ablation"),
    ("v3", "GAIP-V3 (w/o L_pos)", "compare_v3_no_pos.json", "ablation"),
    ("uni", "GAIP-Uni (one adjacency)", "compare_uni.json", "ablation"),
    ("transpose", "TransPose-like", "compare_transpose.json", "peer"),
    ("dip", "DIP-like", "compare_dip.json", "peer"),
    ("gaip_acc30", "GAIP acc/30", "compare_gaip_acc30.json", "investigation"),
]
FIRST = ("dip",)   # trained first: its online evaluation is the slowest, so it overlaps other trainings


def sha(obj):
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:16]


def data_identity(cache, synthetic):
    """What the trainings read: a synthetic count, or the cache's build stamp and per-split totals."""
    if synthetic:
        return {"synthetic": synthetic}
    from .data import read_manifest
    m = read_manifest(cache)
    return {"cache": str(cache), "built": m.get("built"), "code_version": m.get("code_version"),
            "totals": m.get("totals")}


def read_json(path):
    try:
        return json.loads(Path(path).read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None


def write_json(path, obj):
    tmp = Path(str(path) + ".tmp")
    tmp.write_text(json.dumps(obj, indent=2) + "\n")
    os.replace(tmp, path)


class Variant:
    def __init__(self, short, label, config_path, role, args):
        self.short, self.label, self.role = short, label, role
        self.config_path = Path(config_path)
        cfg = apply_overrides(load_config(self.config_path), args.set)
        cfg["train"]["budget_s"] = 60.0 * args.budget_min
        self.cfg = cfg
        self.dir = self.ckpt_dir = Path(args.runs) / short
        self.data = data_identity(args.cache or cfg["data"]["cache"], args.synthetic)
        self.key = sha({"config": cfg, "data": self.data})
        self.args = args

    def log(self, msg):
        print(f"[compare {self.short}] {msg}", flush=True)

    # -- training ----------------------------------------------------------------------------------
    def train(self):
        state = read_json(self.dir / "compare.json") or {}
        if state.get("key") == self.key and state.get("status") == "trained":
            self.log(f"already trained ({state.get('steps')} steps), skipped")
            return state
        fresh = state.get("key") != self.key
        self.dir.mkdir(parents=True, exist_ok=True)
        cmd = [sys.executable, "-m", "models.train", "--config", str(self.config_path), "--out",
               str(self.dir), "--budget-min", repr(self.args.budget_min)]
        cmd += [f"--set={s}" for s in self.args.set]
        if self.args.cache:
            cmd += ["--cache", str(self.args.cache)]
        if self.args.synthetic:
            cmd += ["--synthetic", str(self.args.synthetic)]
        if fresh:
            cmd.append("--fresh")
        state = {"key": self.key, "variant": self.short, "label": self.label, "status": "training",
                 "config_path": str(self.config_path), "budget_s": self.cfg["train"]["budget_s"],
                 "data": self.data, "threads": self.cfg.get("threads"), "command": " ".join(cmd)}
        write_json(self.dir / "compare.json", state)
        self.log(("training" if fresh else "resuming") + f": {' '.join(cmd)}")
        t0 = time.time()
        with open(self.dir / "train.log", "a" if not fresh else "w") as log:
            proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
            _, status, usage = os.wait4(proc.pid, 0)      # this child's own CPU time
            rc = proc.returncode = os.waitstatus_to_exitcode(status)
        if rc != 0:
            raise RuntimeError(f"training {self.short} failed (exit {rc}); see {self.dir / 'train.log'}")
        import torch
        st = torch.load(self.dir / "last.pt", map_location="cpu", weights_only=False)
        state.update(status="trained", steps=int(st["step"]), pretrain_steps=st.get("pre_end"),
                     train_s=round(float(st["elapsed_s"]), 1),
                     process_wall_s=round(time.time() - t0, 1),
                     process_cpu_s=round(usage.ru_utime + usage.ru_stime, 1),
                     best_val_pos_cm=round(float(st["best"]), 3) if st["best"] != float("inf") else None)
        write_json(self.dir / "compare.json", state)
        self.log(f"trained: {state['steps']} steps in {state['train_s'] / 60:.1f} min")
        return state

    # -- export + evaluation (a child process: one thread, its own memory) -------------------------
    def evaluate(self):
        cmd = [sys.executable, "-m", "models.compare", "--eval-run", str(self.ckpt_dir), "--eval-out",
               str(self.dir), "--splits",
               *self.args.splits, "--budget-min", "0"]
        if self.args.cache:
            cmd += ["--cache", str(self.args.cache)]
        if self.args.synthetic:
            cmd += ["--synthetic", str(self.args.synthetic)]
        with open(self.dir / "eval.log", "a") as log:
            rc = subprocess.call(cmd, stdout=log, stderr=subprocess.STDOUT)
        if rc != 0:
            raise RuntimeError(f"evaluating {self.short} failed (exit {rc}); see {self.dir / 'eval.log'}")
        return read_json(self.dir / "eval.json")

    def run(self):
        out = {"short": self.short, "label": self.label, "role": self.role}
        try:
            out["train"] = self.train()
            self.log("exporting and evaluating")
            t0 = time.time()
            out["eval"] = self.evaluate()
            self.log(f"evaluated in {time.time() - t0:.0f} s")
        except (RuntimeError, OSError) as exc:   # the report names the failure; other variants go on
            self.log(f"FAILED: {exc}")
            out["error"] = str(exc)
        return out


def eval_clips(cache, split, synthetic, cfg):
    from .data import read_cache, synthetic_clips
    if synthetic:   # the synthetic stand-in of a split (smoke tests): train.py's val clips, or another seed
        n, frames = max(1, synthetic // 4), cfg["data"].get("synthetic_frames", 600)
        return synthetic_clips(n, frames, cfg["seed"] + (1000 if split == "val" else 2000))
    return read_cache(cache, split)


class ExtraRun(Variant):
    """An already trained run (e.g. runs/cpu, the shipped schedule) scored the same way, not retrained."""

    def __init__(self, spec, args):
        label, sep, path = spec.partition("=")
        if not sep:
            raise SystemExit(f"--extra {spec!r}: expected LABEL=RUN_DIR")
        self.short, self.label, self.role, self.args = "extra_" + Path(path).name, label, "extra", args
        self.ckpt_dir = Path(path)
        self.dir = Path(args.runs) / self.short
        if not any((self.ckpt_dir / f).exists() for f in ("best.pt", "last.pt")):
            raise SystemExit(f"--extra {spec!r}: no best.pt or last.pt in {path}")

    def train(self):
        import torch
        self.dir.mkdir(parents=True, exist_ok=True)
        run = read_json(self.ckpt_dir / "run.json") or {}
        st = torch.load(self.ckpt_dir / "last.pt", map_location="cpu", weights_only=False)
        return {"status": "trained elsewhere", "config_path": run.get("config_path", "?"),
                "command": run.get("command"), "data": {"cache": run.get("data"), "built": (read_json(self.ckpt_dir / "manifest.json") or {}).get("built")},
                "steps": int(st["step"]),
                "pretrain_steps": min(int(st["step"]), int(st["cfg"]["train"]["pretrain_steps"])),
                "train_s": round(float(st["elapsed_s"]), 1), "threads": st["cfg"].get("threads"),
                "best_val_pos_cm": round(float(st["best"]), 3) if st["best"] != float("inf") else None}


def eval_run(ckpt_dir, run_dir, splits, cache_arg, synthetic):
    """Export ckpt_dir/best.pt to run_dir/model.onnx (+ card) and write run_dir/eval.json."""
    import torch
    from gaip_mocap.gaip_blender.engine import Engine
    from gaip_mocap.gaip_blender.model_card import sha256_file, write_card
    from .evaluate import evaluate_clips
    from .export import IO_SPEC, export_onnx, load_checkpoint

    torch.set_num_threads(1)
    ckpt_dir, run_dir = Path(ckpt_dir), Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    ckpt = ckpt_dir / ("best.pt" if (ckpt_dir / "best.pt").exists() else "last.pt")
    graph, st = load_checkpoint(ckpt)
    onnx_path, card_path = run_dir / "model.onnx", run_dir / "model.json"
    src_key = sha({"ckpt_step": st["step"], "ckpt_mtime": ckpt.stat().st_mtime_ns, "ckpt": str(ckpt)})
    card = read_json(card_path)
    if not (card and card.get("source_key") == src_key and onnx_path.exists()):
        export_onnx(graph, onnx_path)
        write_card(onnx_path, card_path, version="0.0.0", name=st["cfg"]["name"], fps=IO_SPEC["fps"],
                   io=IO_SPEC, source_key=src_key, checkpoint=str(ckpt), steps=st["step"],
                   training={"config": st["cfg"], "wall_time_min": round(st["elapsed_s"] / 60, 2)})
    cache = cache_arg or st["cfg"]["data"]["cache"]
    data = data_identity(cache, synthetic)
    engine = Engine(onnx_path, card_path, threads=1, smooth=0, foot_lock=False, anchor=0)  # the network's own output
    settings = {"chunk": engine.chunk, "context": engine.context, "batch": engine.batch}   # offline chunking
    key = sha({"onnx": sha256_file(onnx_path), "splits": list(splits), "data": data, "engine": settings})
    old = read_json(run_dir / "eval.json")
    if old and old.get("key") == key:
        print(f"{run_dir}: evaluation up to date")
        return 0
    results = {}
    for split in splits:
        clips = eval_clips(cache, split, synthetic, st["cfg"])
        if not clips:
            print(f"{run_dir}: no clips in split {split!r}, skipped")
            continue
        t0 = time.time()
        results[split] = evaluate_clips(engine, clips)
        results[split]["seconds"] = round(time.time() - t0, 1)
        print(f"{run_dir}: {split} evaluated in {results[split]['seconds']} s", flush=True)
    write_json(run_dir / "eval.json", {"key": key, "checkpoint": str(ckpt), "steps": st["step"], "engine": settings,
                                       "params": sum(p.numel() for p in graph.parameters()),
                                       "onnx_bytes": onnx_path.stat().st_size, "results": results})
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m models.compare", description=__doc__.split("\n")[0])
    ap.add_argument("--budget-min", type=float, required=True, help="wall-clock training budget per variant")
    ap.add_argument("--parallel", type=int, default=2, help="variants trained at a time (1 thread each)")
    ap.add_argument("--out", default="docs/results.md")
    ap.add_argument("--runs", default="runs/compare", help="one run folder per variant")
    ap.add_argument("--variants", help="comma-separated subset of: " + ",".join(v[0] for v in VARIANTS))
    ap.add_argument("--config-dir", default=str(CONFIG_DIR), help="folder of the compare_*.json configs")
    ap.add_argument("--cache", help="corpus cache (default: the configs' data.cache)")
    ap.add_argument("--splits", nargs="+", default=["val", "crosslab"], help="evaluated splits")
    ap.add_argument("--synthetic", type=int, default=0, metavar="N", help="synthetic motion (smoke tests)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override an entry of every config (as models.train --set)")
    ap.add_argument("--extra", action="append", default=[], metavar="LABEL=RUN_DIR",
                    help="also score an already trained run (not budget-matched; e.g. the shipped runs/cpu)")
    ap.add_argument("--eval-run", help=argparse.SUPPRESS)   # child process: export + evaluate one run
    ap.add_argument("--eval-out", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.eval_run:
        return eval_run(args.eval_run, args.eval_out or args.eval_run, args.splits, args.cache, args.synthetic)
    if args.budget_min <= 0:
        raise SystemExit("--budget-min must be > 0")

    wanted = args.variants.split(",") if args.variants else [v[0] for v in VARIANTS]
    unknown = set(wanted) - {v[0] for v in VARIANTS}
    if unknown:
        raise SystemExit(f"unknown variants {sorted(unknown)}; choose from {[v[0] for v in VARIANTS]}")
    variants = [Variant(s, label, Path(args.config_dir) / f, role, args)
                for s, label, f, role in VARIANTS if s in wanted]
    variants += [ExtraRun(spec, args) for spec in args.extra]
    order = sorted(variants, key=lambda v: (v.short not in FIRST, v.role != "extra"))   # extras: eval only
    t0 = time.time()
    with ThreadPoolExecutor(max_workers=max(1, args.parallel)) as pool:
        done = dict(zip([v.short for v in order], pool.map(lambda v: v.run(), order)))
    results = [done[v.short] for v in variants]
    failed = [r["short"] for r in results if "error" in r]
    from .compare_report import write_report
    command = "python -m models.compare " + shlex.join(argv if argv is not None else sys.argv[1:])
    out = write_report(results, args, command, time.time() - t0)
    print(f"wrote {out} and its charts" + (f"; FAILED: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
