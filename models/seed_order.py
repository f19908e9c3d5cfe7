"""Does the order of variants hold across seeds? Step-matched runs of several variants, each trained with
two or more seeds, scored the same way as models.compare, and the reference compared cell by cell.

    python -m models.seed_order --run GAIP=runs/seeds/gaip_s{seed} --run TransPose-like=runs/seeds/transpose_s{seed} ...
           [--seeds 0 1] [--reference GAIP] [--splits val crosslab] [--json OUT]

Each run folder ({seed} filled in) is exported and evaluated by models.compare.eval_run (its best.pt; clean
cache IMUs, offline and online, into <run>/eval/eval.json, reused when up to date). Printed: offline and
online SIP / angle / position / jitter per variant and seed, then per seed how many of the cells (split x
mode x metric) the reference is better in against each variant, and whether the verdict ("the
reference is better in most cells") is the same for every seed.
"""
import argparse
import json
import sys
from pathlib import Path

KEYS = ("sip_deg", "ang_deg", "pos_cm", "jitter")


def cells(result, splits):
    """{(split, mode, key): mean} of one eval.json's results."""
    out = {}
    for split in splits:
        for mode in ("offline", "online"):
            m = result.get(split, {}).get(mode) or {}
            for k in KEYS:
                if m.get(k):
                    out[(split, mode, k)] = m[k]["mean"]
    return out


def order(figures, reference):
    """figures: {label: {seed: {cell: value}}} (lower is better) -> {label: {seed: (reference better, cells)}}
    for every label but the reference."""
    out = {}
    for label, by_seed in figures.items():
        if label == reference:
            continue
        out[label] = {}
        for seed, cell_values in by_seed.items():
            ref = figures[reference][seed]
            common = [c for c in cell_values if c in ref]
            out[label][seed] = (sum(ref[c] < cell_values[c] for c in common), len(common))
    return out


def verdicts(wins):
    """{label: {seed: (better, n)}} -> {label: (verdict per seed, same for all seeds)}; verdict: the reference
    is better in more than half of the cells."""
    out = {}
    for label, by_seed in wins.items():
        per_seed = {seed: better * 2 > n for seed, (better, n) in by_seed.items()}
        out[label] = (per_seed, len(set(per_seed.values())) == 1)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m models.seed_order", description=__doc__.split("\n")[0])
    ap.add_argument("--run", action="append", required=True, metavar="LABEL=DIR_WITH_{seed}")
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    ap.add_argument("--reference", default=None, help="the label every other variant is compared with (default: the first)")
    ap.add_argument("--splits", nargs="+", default=["val", "crosslab"])
    ap.add_argument("--cache", default=None)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    from .compare import eval_run

    runs = {}
    for item in args.run:
        label, sep, pattern = item.partition("=")
        if not sep or "{seed}" not in pattern:
            raise SystemExit(f"--run {item!r}: expected LABEL=DIR with {{seed}} in DIR")
        runs[label] = pattern
    reference = args.reference or next(iter(runs))
    if reference not in runs:
        raise SystemExit(f"--reference {reference!r} is none of the --run labels")
    figures = {}
    for label, pattern in runs.items():
        figures[label] = {}
        for seed in args.seeds:
            run = Path(pattern.format(seed=seed))
            if not any((run / f).exists() for f in ("best.pt", "last.pt")):
                raise SystemExit(f"{label}, seed {seed}: no best.pt or last.pt in {run}")
            eval_run(run, run / "eval", args.splits, args.cache, 0)
            result = json.loads((run / "eval" / "eval.json").read_text())["results"]
            figures[label][seed] = cells(result, args.splits)
    print("| variant | seed | " + " | ".join(f"{s} {m}" for s in args.splits for m in ("offline", "online")) + " |")
    print("|---|---|" + "---|" * (2 * len(args.splits)))
    for label, by_seed in figures.items():
        for seed, c in by_seed.items():
            row = [" / ".join(f"{c[(s, m, k)]:.2f}" if (s, m, k) in c else "–" for k in KEYS)
                   for s in args.splits for m in ("offline", "online")]
            print(f"| {label} | {seed} | " + " | ".join(row) + " |")
    wins = order(figures, reference)
    print()
    print(f"{reference} better than ... in cells (split x mode x SIP/angle/position/jitter), per seed:")
    for label, (per_seed, same) in verdicts(wins).items():
        counts = ", ".join(f"seed {s}: {wins[label][s][0]}/{wins[label][s][1]}" for s in args.seeds)
        print(f"  {label}: {counts}; order {'the same' if same else 'NOT the same'} for every seed")
    if args.json:
        args.json.write_text(json.dumps({"reference": reference, "seeds": args.seeds, "splits": args.splits,
                                         "figures": {lab: {str(s): {"/".join(c): v for c, v in cs.items()}
                                                           for s, cs in by_s.items()} for lab, by_s in figures.items()},
                                         "wins": {lab: {str(s): list(w) for s, w in by_s.items()}
                                                  for lab, by_s in wins.items()}}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
