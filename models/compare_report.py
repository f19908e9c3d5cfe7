"""docs/results.md and its bar charts from the results of models.compare (tables like the paper's 3-5).

Notes written by hand after a run go into <out stem>_notes.md beside the report (docs/results_notes.md);
the report includes them verbatim under "Findings", so rerunning the command does not lose them.
"""
import datetime as dt
import os
import platform
import textwrap
from pathlib import Path

METRICS = [("sip_deg", "SIP Err (deg)", "sip"), ("ang_deg", "Ang Err (deg)", "ang"),
           ("pos_cm", "Pos Err (cm)", "pos"), ("jitter", "Jitter (100 m/s^3)", "jitter")]
SPLIT_NAMES = {"val": "validation subjects (CMU 1, 94)", "crosslab": "cross-lab (HDM05)"}
MODES = ("offline", "online")


def metric(r, split, mode, key):
    """{"mean", "std"} or None."""
    try:
        return r["eval"]["results"][split][mode][key]
    except (KeyError, TypeError):
        return None


def fmt(m):
    return "n/a" if m is None else f"{m['mean']:.2f} (± {m['std']:.2f})"


def splits_of(results, wanted):
    have = set()
    for r in results:
        have |= set(((r.get("eval") or {}).get("results") or {}).keys())
    return [s for s in wanted if s in have]


def table(results, splits, mode):
    """Markdown rows: one block per split, one row per metric, one column per variant; best in bold."""
    head = "| data | metric | " + " | ".join(r["label"] for r in results) + " |"
    lines = [head, "|" + "---|" * (len(results) + 2)]
    for split in splits:
        for i, (key, name, _) in enumerate(METRICS):
            vals = [metric(r, split, mode, key) for r in results]
            means = [v["mean"] for v in vals if v is not None]
            best = min(means) if means else None
            cells = [f"**{fmt(v)}**" if v is not None and v["mean"] == best and len(means) > 1 else fmt(v)
                     for v in vals]
            lines.append(f"| {split if i == 0 else ''} | {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def wins(results, splits, mode, short="gaip"):
    """(metric/split pairs where `short` has the lowest mean, pairs compared)."""
    won = total = 0
    for split in splits:
        for key, _, _ in METRICS:
            vals = {r["short"]: metric(r, split, mode, key) for r in results}
            if vals.get(short) is None or sum(v is not None for v in vals.values()) < 2:
                continue
            total += 1
            won += vals[short]["mean"] <= min(v["mean"] for v in vals.values() if v is not None)
    return won, total


def training_table(results):
    lines = ["| variant | config | params | threads | steps (pretrain + joint) | training wall min "
             "| process CPU min | train-time val pos (cm) |", "|---|---|---|---|---|---|---|---|"]
    for r in results:
        t = r.get("train") or {}
        if "error" in r and not t.get("steps"):
            lines.append(f"| {r['label']} | | | | FAILED: {r['error']} | | | |")
            continue
        pre = t.get("pretrain_steps")
        steps = t.get("steps")
        split = f"{steps} ({pre} + {steps - pre})" if pre is not None and steps is not None else f"{steps}"
        cpu = t.get("process_cpu_s")
        params = (r.get("eval") or {}).get("params")
        lines.append(f"| {r['label']} | `{Path(t.get('config_path', '?')).name}` | "
                     f"{'?' if params is None else f'{params:,}'} | {t.get('threads', 1)} | "
                     f"{split} | {t.get('train_s', 0) / 60:.1f} | {'?' if cpu is None else f'{cpu / 60:.1f}'} | "
                     f"{t.get('best_val_pos_cm')} |")
    return "\n".join(lines)


def data_section(results, args):
    if args.synthetic:
        return [f"- Data: synthetic motion ({args.synthetic} clips; smoke test, not a result)."]
    from .evaluate import manifest_summary
    datas = [r["train"]["data"] for r in results if r.get("train") and r["role"] != "extra"]
    cache = args.cache or (datas[0].get("cache") if datas else None) or "cache/corpus"
    builds = {(d.get("built"), d.get("code_version")) for d in datas}
    same = ("all variants trained on this same build" if len(builds) == 1 else
            f"**the variants trained on {len(builds)} different cache builds** (it was rebuilt during the run)")
    lines = [f"- Data: corpus cache `{cache}`, built {datas[0].get('built') if datas else '?'}; {same}. "
             "Training uses the train split plus its mirror image (data.mirror)."]
    for split, d in manifest_summary(cache)["splits"].items():
        subj = ", ".join(d["subjects"][:8]) + (" …" if len(d["subjects"]) > 8 else "")
        lines.append(f"  - {split}: {d['clips']} clips, {d['frames']:,} frames ({d['minutes']} min), "
                     f"subjects {subj}")
    for r in results:
        if r["role"] == "extra" and r.get("train"):
            built = r["train"]["data"].get("built")
            lines.append(f"- {r['label']}: trained outside this command (--extra, its own schedule), cache "
                         f"built {built}" + ("" if built == datas[0].get("built") else " — **a different build**"))
    return lines


def chart(results, splits, key, name, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    series = [(s, m) for s in splits for m in MODES]
    x = np.arange(len(results))
    width = 0.8 / max(len(series), 1)
    fig, ax = plt.subplots(figsize=(max(6, 1.3 * len(results) + 2), 4))
    for i, (split, mode) in enumerate(series):
        vals = [metric(r, split, mode, key) for r in results]
        mean = [v["mean"] if v else np.nan for v in vals]
        std = [v["std"] if v else 0 for v in vals]
        ax.bar(x - 0.4 + width * (i + 0.5), mean, width, yerr=std, capsize=2, label=f"{split} {mode}")
    ax.set_xticks(x)
    ax.set_xticklabels([textwrap.fill(r["label"], 16) for r in results], fontsize=8)
    ax.set_ylabel(name)
    ax.set_title(f"{name}: mean ± std over sequences (lower is better)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(results, args, command, seconds):
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    splits = splits_of(results, args.splits)
    peers = [r for r in results if r["role"] in ("peer", "both")]
    peers = [r for r in peers if r["role"] == "peer"] + [r for r in peers if r["role"] == "both"]
    ablations = [r for r in results if r["role"] == "ablation"] + [r for r in results if r["role"] == "both"]
    now = dt.datetime.now().strftime("%Y-%m-%d %H:%M")
    md = ["# GAIP beside its peers and its ablations", "",
          f"Generated {now} by `{command}` (this invocation: {seconds / 60:.0f} min; it reuses variants already "
          f"trained with the same config, budget and data). Do not edit: rerun the command. Hand-written notes "
          f"go into `{out.stem}_notes.md`, included below under Findings.", "",
          "## Setup"]
    md += data_section(results, args)
    md += [f"- Training: `python -m models.train` with each variant's `models/configs/compare_*.json`, a "
           f"wall-clock budget of {args.budget_min:g} min each (train.budget_s: pretrain gets the configs' "
           f"pretrain share of the time, the cosine learning rate runs over each phase's share), "
           f"{args.parallel} variant(s) at a time, one torch thread each, on this machine ({os.cpu_count()} "
           f"cores shared with other jobs, {platform.processor() or platform.machine()}). Same seed, same "
           "window sampler, same training and validation splits for all.",
           "- Evaluation: each run's best.pt (lowest training-time validation position error; last.pt if the "
           "run never validated in its joint phase) exported to ONNX with the shipped I/O contract, scored by "
           "`gaip_blender.engine` + `mocap_data.metrics` (`models.evaluate.evaluate_clips`, the same code as "
           "`python -m gaip_blender evaluate`). Offline = whole sequences (engine chunking); online = 20 past + "
           "current + 5 future frames, output at index 20. Per-sequence means, then mean ± std over sequences. "
           "Clean synthesised IMUs (no sensor noise).",
           "- Mesh error: unavailable (no SMPL body model is shipped), not 0; omitted from the tables.",
           "- Note: the validation subjects also chose each run's best checkpoint; the cross-lab set (HDM05, a "
           "different lab, never seen in training or selection) is the unbiased one.", "",
           "## Training", "", training_table(results), ""]
    gt = {s: next((r["eval"]["results"][s].get("ground_truth_jitter") for r in results
                   if (r.get("eval") or {}).get("results", {}).get(s)), None) for s in splits}
    md += ["Ground-truth jitter for reference: " + ", ".join(
        f"{s} {v:.2f}" for s, v in gt.items() if v is not None) + " (100 m/s^3).", ""]
    ref = ([r for r in results if r["short"] == "gaip"] + [r for r in results if r["short"] == "transpose"]
           + [r for r in results if r["role"] in ("investigation", "extra")])
    blocks = [("Table 3 — offline, GAIP vs peers", peers, "offline"),
              ("Table 4 — online, GAIP vs peers", peers, "online"),
              ("Table 5 — offline ablations", ablations, "offline"),
              ("Table 5b — online ablations", ablations, "online")]
    if len(ref) > 1:
        blocks += [("Investigations — offline", ref, "offline"), ("Investigations — online", ref, "online")]
    summary = []
    for title, rows, mode in blocks:
        if not rows:
            continue
        md += [f"## {title}", ""]
        if rows is ref:
            md += ["GAIP with one input or schedule change (same budget), beside the TransPose-like peer; runs "
                   "passed with --extra were trained elsewhere with their own schedule (not budget-matched).", ""]
        md += [table(rows, splits, mode), ""]
        if rows is not ref:
            won, total = wins(rows, splits, mode)
            summary.append(f"- {title}: GAIP has the lowest mean in {won} of {total} (split, metric) cells.")
    md += ["## Summary (computed from the tables)", ""] + summary + [""]
    md += ["## Charts", ""]
    for key, name, short in METRICS:
        png = out.with_name(f"{out.stem}_{short}.png")
        chart(results, splits, key, name, png)
        md.append(f"![{name}]({png.name})")
    md.append("")
    notes = out.with_name(f"{out.stem}_notes.md")
    md += ["## Findings", ""]
    md += [notes.read_text().strip(), ""] if notes.exists() else ["(no notes yet)", ""]
    failed = [r for r in results if "error" in r]
    if failed:
        md += ["## Failed variants", ""] + [f"- {r['label']}: {r['error']}" for r in failed] + [""]
    out.write_text("\n".join(md))
    return out
