"""Pose models side by side on the release grid: split x sensor noise x mode, one evaluate run a cell.

    python -m gaip_mocap.devtools.model_report --model 1.1.0=models/gaip.onnx --model cand=/tmp/c/gaip.onnx
           [--cache cache/corpus] [--splits val crosslab_select crosslab_report] [--noise none light field]
           [--modes offline online]
           [--jobs 2] [--out runs/model_report] [--json OUT] [--markdown] [--online-blend on|off]
           [--smooth SIGMA] [--foot-lock on|off] [--anchor STRENGTH] [--mirror on|off]

Each cell is `python -m gaip_blender evaluate --model M --source <the split's clips> --noise N --mode X
--json <out>/<label>/<split>_<noise>_<mode>.json`, as a user would run it (`field` calibrates). The
split's clips are the source files the corpus cache lists for it (val: the validation subjects; crosslab:
HDM05), read raw. A split may also be a group of mocap_data.corpus.SPLIT_GROUPS ("crosslab_select": the
HDM05 actor designs are selected on; "crosslab_report": the others) or a subject id ("hdm05:bk"): its
cell is the whole split's, and its figures are the mean over that group's sequences (each file's sensor
seed depends on the file alone, so they equal a run on the group's files). A cell whose JSON is newer
than its model, made with the same --online-blend and --smooth (output smoothing, sigma in frames; default
the engine's; cells written before it existed are unsmoothed, 0), is reused, so an interrupted report
resumes. Use a fresh --out for another --smooth: a cell's file name does not carry it. --foot-lock is
off by default here: the grid compares pose models, and the lock (gaip_blender.foot_lock) comes with a
translation graph that not every model has; on scores the legs as a bake keys them (a cell is reused only
with the same setting; cells written before it existed had none). --anchor: the engine's sensor anchoring
(gaip_blender.sensor_anchor; default the engine's, as a user gets it; 0: the network's own sensor bones;
cells written before it existed had 0, and a cell is reused only with the same strength). --mirror: the
offline cells' mirror mean (gaip_blender.mirror_mean; default on, the engine's; cells written before it
existed had none, and an offline cell is reused only with the same setting).
Prints one table: a row per cell, a column per model, "SIP / angle / position / jitter".
"""
import argparse
import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from gaip_mocap.gaip_blender.engine import DEFAULT_MIRROR
from gaip_mocap.gaip_blender.errors import InputError
from gaip_mocap.gaip_blender.output_smoothing import DEFAULT_SIGMA
from gaip_mocap.gaip_blender.sensor_anchor import DEFAULT_STRENGTH
from gaip_mocap.mocap_data.corpus import SPLIT_GROUPS, read_manifest, selected
from gaip_mocap.mocap_data.metrics import aggregate

from .commands.anchor_option import anchor_strength
from .commands.smooth_option import smoothing_sigma

KEYS = ("sip_deg", "ang_deg", "pos_cm", "jitter")


def split_sources(cache, split):
    """The raw source files of a split, a subject or a group, from the cache's manifest (mirrored
    copies left out)."""
    manifest = read_manifest(cache)
    root = Path(manifest["root"])
    files = sorted({c["file"] for c in selected(manifest["clips"], split) if not c.get("mirrored")})
    if not files:
        raise InputError(f"the cache lists no clips of split {split!r}", path=Path(cache) / "manifest.json")
    return [root / f for f in files]


def cell_split(cache, name):
    """The split whose evaluate run holds `name`'s sequences: itself, a group's split, a subject's split."""
    if name in SPLIT_GROUPS:
        return SPLIT_GROUPS[name][0]
    splits = {c["split"] for c in selected(read_manifest(cache)["clips"], name)}
    if len(splits) != 1:
        raise InputError(f"{name!r} names clips of {len(splits)} splits, expected one",
                         path=Path(cache) / "manifest.json")
    return splits.pop()


def cell_path(out, label, split, noise, mode):
    return Path(out) / label / f"{split}_{noise}_{mode}.json"


def reusable(path, model, mode, blend, smooth=DEFAULT_SIGMA, foot_lock=False, anchor=DEFAULT_STRENGTH,
             mirror=DEFAULT_MIRROR):
    """A cell newer than its model, made with the same smoothing (cells written before it existed are
    unsmoothed), and an online one with the same blend setting (cells written before the blend existed
    read index 20 alone)."""
    if not path.exists() or path.stat().st_mtime <= Path(model).stat().st_mtime:
        return False
    cell = json.loads(path.read_text())
    if float(cell.get("smooth", 0.0)) != float(smooth) or bool(cell.get("foot_lock", False)) != bool(foot_lock):
        return False
    if float(cell.get("anchor", 0.0)) != float(anchor):
        return False
    if mode == "offline" and bool(cell.get("mirror", False)) != bool(mirror):
        return False
    return mode != "online" or cell.get("online_blend", False) == blend


def run_cell(model, sources, noise, mode, path, blend=True, smooth=DEFAULT_SIGMA, foot_lock=False,
             anchor=DEFAULT_STRENGTH, mirror=DEFAULT_MIRROR):
    if reusable(path, model, mode, blend, smooth, foot_lock, anchor, mirror):
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "gaip_blender", "evaluate", "--model", str(model), "--noise", noise,
           "--mode", mode, "--json", str(path), "--online-blend", "on" if blend else "off",
           "--smooth", repr(float(smooth)), "--foot-lock", "on" if foot_lock else "off", "--anchor", repr(float(anchor)),
           "--mirror", "on" if mirror else "off",
           "--source", *map(str, sources)]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[:10])} ... failed ({done.returncode}): {done.stderr[-2000:]}")
    return path


def figures(path, sources=None):
    """Mean figures of a cell; with `sources` (paths), of those sequences only."""
    result = json.loads(Path(path).read_text())
    if sources is None:
        m = result["metrics"]
    else:
        wanted = {str(p) for p in sources}
        per_seq = [s for s in result["per_sequence"] if s["source"] in wanted]
        if len(per_seq) != len(wanted):
            raise InputError(f"the cell holds {len(per_seq)} of the group's {len(wanted)} sequences", path=path)
        m = aggregate(per_seq)
    return {k: (m[k]["mean"] if m.get(k) else None) for k in KEYS}


def table(models, cells, out, groups):
    """groups: split name -> (cell split, source paths or None for the whole cell)."""
    head = "| split | noise | mode | " + " | ".join(models) + " |"
    lines = [head, "|" + "---|" * (3 + len(models))]
    for split, noise, mode in cells:
        base, sources = groups[split]
        vals = [figures(cell_path(out, label, base, noise, mode), sources) for label in models]
        row = []
        for v in vals:
            row.append(" / ".join("n/a" if v[k] is None else f"{v[k]:.2f}" for k in KEYS))
        lines.append(f"| {split} | {noise} | {mode} | " + " | ".join(row) + " |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m gaip_mocap.devtools.model_report", description=__doc__.split("\n")[0])
    ap.add_argument("--model", action="append", required=True, metavar="LABEL=ONNX")
    ap.add_argument("--cache", default="cache/corpus")
    ap.add_argument("--splits", nargs="+", default=["val", "crosslab_select", "crosslab_report"])
    ap.add_argument("--noise", nargs="+", default=["none", "light", "field"])
    ap.add_argument("--modes", nargs="+", default=["offline", "online"])
    ap.add_argument("--jobs", type=int, default=max(1, min(2, os.cpu_count() or 1)))
    ap.add_argument("--out", default="runs/model_report")
    ap.add_argument("--json", type=Path, help="write every cell's figures as JSON")
    ap.add_argument("--online-blend", choices=("on", "off"), default="on",
                    help="online cells blend the windows holding each frame (on) or read index 20 (off)")
    ap.add_argument("--smooth", type=smoothing_sigma, default=DEFAULT_SIGMA, metavar="SIGMA",
                    help=f"output smoothing of every cell, sigma in frames (default {DEFAULT_SIGMA:g}; 0: off)")
    ap.add_argument("--foot-lock", choices=("on", "off"), default="off",
                    help="score the legs the foot lock keys (models with a translation graph only; default off)")
    ap.add_argument("--anchor", type=anchor_strength, default=DEFAULT_STRENGTH, metavar="STRENGTH",
                    help=f"sensor anchoring of every cell (default {DEFAULT_STRENGTH:g}, the engine's; 0: off)")
    ap.add_argument("--mirror", choices=("on", "off"), default="on" if DEFAULT_MIRROR else "off",
                    help="offline cells average each take's solve with its mirror image's (default: the engine's)")
    args = ap.parse_args(argv)
    models = {}
    for item in args.model:
        label, sep, path = item.partition("=")
        if not sep or not label or not Path(path).is_file():
            raise SystemExit(f"--model {item!r}: expected LABEL=PATH to an existing .onnx")
        models[label] = Path(path)
    cells = [(s, n, m) for s in args.splits for n in args.noise for m in args.modes]
    groups = {}
    for s in args.splits:
        base = cell_split(args.cache, s)
        groups[s] = (base, None if base == s else split_sources(args.cache, s))
    bases = sorted({b for b, _ in groups.values()})
    sources = {b: split_sources(args.cache, b) for b in bases}
    blend = args.online_blend == "on"
    jobs = [(models[label], sources[b], n, m, cell_path(args.out, label, b, n, m), blend, args.smooth,
             args.foot_lock == "on", args.anchor, args.mirror == "on")
            for label in models for b in bases for n in args.noise for m in args.modes]
    with ThreadPoolExecutor(args.jobs) as pool:
        for path in pool.map(lambda j: run_cell(*j), jobs):
            print(f"[model_report] {path}", flush=True)
    print(table(list(models), cells, args.out, groups))
    if args.json:
        args.json.write_text(json.dumps({label: {f"{s}_{n}_{m}": figures(cell_path(args.out, label, groups[s][0], n, m),
                                                                         groups[s][1])
                                                 for s, n, m in cells} for label in models}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
