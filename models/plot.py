"""Plot the loss curves of a training run to a PNG.

    python -m models.plot [--run runs/cpu] [--out runs/cpu/losses.png]
"""
import argparse
import csv
import sys
from pathlib import Path


def read_csv(path):
    if not Path(path).exists():
        return []
    with open(path) as f:
        return list(csv.DictReader(f))


def series(rows, key):
    pts = [(int(r["step"]), float(r[key])) for r in rows if r.get(key) not in (None, "")]
    return [p[0] for p in pts], [p[1] for p in pts]


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m models.plot")
    ap.add_argument("--run", default="runs/cpu", help="training output folder (train.csv, val.csv)")
    ap.add_argument("--out", help="PNG path (default <run>/losses.png)")
    args = ap.parse_args(argv)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run = Path(args.run)
    train, val = read_csv(run / "train.csv"), read_csv(run / "val.csv")
    if not train:
        raise SystemExit(f"{run / 'train.csv'}: no training log")
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.5))
    for key in ("loss_l", "loss_a", "loss_rot", "loss_pos"):
        x, y = series(train, key)
        if x:
            axes[0].plot(x, y, label=key[5:])
    axes[0].set_yscale("log")
    axes[0].set_title("regression losses (train)")
    for key in ("loss_adv", "loss_d"):
        x, y = series(train, key)
        if x:
            axes[1].plot(x, y, label=key[5:])
    axes[1].set_title("LSGAN: L_adv (regressor), L_D (discriminator)")
    for key, lab in (("val_ang_deg", "angle error (deg)"), ("val_pos_cm", "position error (cm)")):
        x, y = series(val, key)
        if x:
            axes[2].plot(x, y, marker="o", label=lab)
    axes[2].set_title("validation")
    pre = [int(r["step"]) for r in train if r["phase"] == "pretrain"]
    for ax in axes:
        if pre:
            ax.axvline(max(pre), color="grey", ls=":", lw=1)
        ax.set_xlabel("step")
        ax.legend()
        ax.grid(alpha=0.3)
    fig.suptitle(f"{run.name}: pretrain | joint (dotted line)")
    fig.tight_layout()
    out = Path(args.out or run / "losses.png")
    fig.savefig(out, dpi=90)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
