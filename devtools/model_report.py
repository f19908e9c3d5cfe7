"""Pose models side by side on the release grid: split x sensor noise x mode, one evaluate run a cell.

    python -m gaip_mocap.devtools.model_report --model 1.1.0=models/gaip.onnx --model cand=/tmp/c/gaip.onnx
           [--cache cache/corpus] [--splits val crosslab] [--noise none light field] [--modes offline online]
           [--jobs 2] [--out runs/model_report] [--json OUT] [--markdown]

Each cell is `python -m gaip_blender evaluate --model M --source <the split's clips> --noise N --mode X
--json <out>/<label>/<split>_<noise>_<mode>.json`, as a user would run it (`field` calibrates). The
split's clips are the source files the corpus cache lists for it (val: the validation subjects; crosslab:
HDM05), read raw. A cell whose JSON is newer than its model is reused, so an interrupted report resumes.
Prints one table: a row per cell, a column per model, "SIP / angle / position / jitter".
"""
import argparse
import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from gaip_mocap.gaip_blender.errors import InputError

KEYS = ("sip_deg", "ang_deg", "pos_cm", "jitter")


def split_sources(cache, split):
    """The raw source files of a split, from the cache's manifest (mirrored copies left out)."""
    manifest = json.loads((Path(cache) / "manifest.json").read_text())
    root = Path(manifest["root"])
    files = sorted({c["file"] for c in manifest["clips"] if c.get("split") == split and not c.get("mirrored")})
    if not files:
        raise InputError(f"the cache lists no clips of split {split!r}", path=Path(cache) / "manifest.json")
    return [root / f for f in files]


def cell_path(out, label, split, noise, mode):
    return Path(out) / label / f"{split}_{noise}_{mode}.json"


def run_cell(model, sources, noise, mode, path):
    if path.exists() and path.stat().st_mtime > Path(model).stat().st_mtime:
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "gaip_blender", "evaluate", "--model", str(model), "--noise", noise,
           "--mode", mode, "--json", str(path), "--source", *map(str, sources)]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[:10])} ... failed ({done.returncode}): {done.stderr[-2000:]}")
    return path


def figures(path):
    m = json.loads(Path(path).read_text())["metrics"]
    return {k: (m[k]["mean"] if m.get(k) else None) for k in KEYS}


def table(models, cells, out):
    head = "| split | noise | mode | " + " | ".join(models) + " |"
    lines = [head, "|" + "---|" * (3 + len(models))]
    for split, noise, mode in cells:
        vals = [figures(cell_path(out, label, split, noise, mode)) for label in models]
        row = []
        for v in vals:
            row.append(" / ".join("n/a" if v[k] is None else f"{v[k]:.2f}" for k in KEYS))
        lines.append(f"| {split} | {noise} | {mode} | " + " | ".join(row) + " |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m gaip_mocap.devtools.model_report", description=__doc__.split("\n")[0])
    ap.add_argument("--model", action="append", required=True, metavar="LABEL=ONNX")
    ap.add_argument("--cache", default="cache/corpus")
    ap.add_argument("--splits", nargs="+", default=["val", "crosslab"])
    ap.add_argument("--noise", nargs="+", default=["none", "light", "field"])
    ap.add_argument("--modes", nargs="+", default=["offline", "online"])
    ap.add_argument("--jobs", type=int, default=max(1, min(2, os.cpu_count() or 1)))
    ap.add_argument("--out", default="runs/model_report")
    ap.add_argument("--json", type=Path, help="write every cell's figures as JSON")
    args = ap.parse_args(argv)
    models = {}
    for item in args.model:
        label, sep, path = item.partition("=")
        if not sep or not label or not Path(path).is_file():
            raise SystemExit(f"--model {item!r}: expected LABEL=PATH to an existing .onnx")
        models[label] = Path(path)
    cells = [(s, n, m) for s in args.splits for n in args.noise for m in args.modes]
    sources = {s: split_sources(args.cache, s) for s in args.splits}
    jobs = [(models[label], sources[s], n, m, cell_path(args.out, label, s, n, m))
            for label in models for s, n, m in cells]
    with ThreadPoolExecutor(args.jobs) as pool:
        for path in pool.map(lambda j: run_cell(*j), jobs):
            print(f"[model_report] {path}", flush=True)
    print(table(list(models), cells, args.out))
    if args.json:
        args.json.write_text(json.dumps({label: {f"{s}_{n}_{m}": figures(cell_path(args.out, label, s, n, m))
                                                 for s, n, m in cells} for label in models}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
