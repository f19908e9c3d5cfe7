"""How much the adversary moves the regressor: gradient shares of each loss term and D's score statistics.

    python -m models.adv_probe --checkpoint runs/b256_control/last.pt [--cache cache/corpus] [--batches 4]

For a checkpoint with a discriminator (a joint-phase run) and a few training windows (no augmentation):
- D's scores on ground-truth and predicted poses: mean and the share saturated (within 0.02 of 0 or 1);
- the norm of each loss term's gradient on the regressor's weights, the adversarial one times the run's
  adv_weight, and its share of the total;
- dL_adv/dz, the gradient of the generator's LSGAN term with respect to D's last pre-sigmoid value z,
  against what it would be with raw (unsquashed) scores, 2 (z - 1): how much the sigmoid shrinks it;
  and the gradient share LSGAN on the raw score would have at the same weight (not in the total).
Prints JSON. Nothing is trained.
"""
import argparse
import json
import sys

import torch

from . import losses as L
from .data import WindowSampler, prepare, read_cache
from .discriminator import Discriminator
from .fk_torch import sixd_to_matrix
from .regressor import build_model
from .train import train_settings


def grad_norm(loss, params):
    grads = torch.autograd.grad(loss, params, retain_graph=True, allow_unused=True)
    return float(torch.sqrt(sum((g ** 2).sum() for g in grads if g is not None)))


def probe(st, clips, batches, seed=0):
    cfg = st["cfg"]
    tc = train_settings(cfg)
    model = build_model(cfg["model"])
    model.load_state_dict(st["model"])
    model.train()
    disc = Discriminator(**cfg.get("disc", {}))
    disc.load_state_dict(st["disc"])
    disc.requires_grad_(False)
    params = [p for p in model.parameters() if p.requires_grad]
    dc = cfg["data"]
    sampler = WindowSampler(clips, dc["window"], dc["step"], min(int(dc["batch"]), 64), seed)
    rows = []
    for _ in range(batches):
        batch = sampler.next()
        tgt = L.targets(batch)
        pred = model(batch["ori"], batch["acc"])
        terms = {"loss_rot": L.loss_rot(pred["rot6d"], tgt), "loss_pos": L.loss_fk(pred["rot6d"], tgt)}
        if "leaf" in pred:
            terms["loss_l"] = L.loss_leaf(pred["leaf"], tgt)
            terms["loss_a"] = L.loss_pos_all(pred["pos"], tgt)
        z_fake = disc.logit(sixd_to_matrix(pred["rot6d"]))
        with torch.no_grad():
            z_real = disc.logit(tgt["rot"])
        s_fake, s_real = torch.sigmoid(z_fake), torch.sigmoid(z_real)
        terms["loss_adv_weighted"] = tc["adv_weight"] * ((s_fake - 1.0) ** 2).mean()
        norms = {k: grad_norm(v, params) for k, v in terms.items()}
        total = sum(v for k, v in terms.items())
        norms["total"] = grad_norm(total, params)
        # the same weight on LSGAN with raw scores (what the term would push with, not part of the total)
        norms["loss_adv_raw_weighted"] = grad_norm(tc["adv_weight"] * ((z_fake - 1.0) ** 2).mean(), params)
        sig = s_fake.detach()
        d_sig = (2 * (sig - 1) * sig * (1 - sig)).abs().mean()      # d(s-1)^2/dz through the sigmoid
        d_raw = (2 * (z_fake.detach() - 1)).abs().mean()            # LSGAN on the raw score z
        rows.append({"grad_norm": norms,
                     "adv_share": norms["loss_adv_weighted"] / max(norms["total"], 1e-30),
                     "adv_raw_share": norms["loss_adv_raw_weighted"] / max(norms["total"], 1e-30),
                     "score_real_mean": float(s_real.mean()), "score_fake_mean": float(s_fake.detach().mean()),
                     "saturated_share": float(((torch.cat([s_real, sig]) < 0.02) |
                                               (torch.cat([s_real, sig]) > 0.98)).float().mean()),
                     "dadv_dz_sigmoid": float(d_sig), "dadv_dz_raw": float(d_raw),
                     "losses": {k: float(v.detach()) for k, v in terms.items()}})

    def mean(f):
        return sum(f(r) for r in rows) / len(rows)
    return {"step": st.get("step"), "adv_weight": tc["adv_weight"], "batches": len(rows),
            "adv_share_of_gradient": mean(lambda r: r["adv_share"]),
            "adv_raw_share_of_gradient": mean(lambda r: r["adv_raw_share"]),
            "grad_norm": {k: mean(lambda r, k=k: r["grad_norm"][k]) for k in rows[0]["grad_norm"]},
            "score_real_mean": mean(lambda r: r["score_real_mean"]),
            "score_fake_mean": mean(lambda r: r["score_fake_mean"]),
            "saturated_share": mean(lambda r: r["saturated_share"]),
            "dadv_dz_sigmoid": mean(lambda r: r["dadv_dz_sigmoid"]),
            "dadv_dz_raw": mean(lambda r: r["dadv_dz_raw"]),
            "losses": {k: mean(lambda r, k=k: r["losses"][k]) for k in rows[0]["losses"]}}


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m models.adv_probe", description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--cache", default=None, help="corpus cache (default: the run's data.cache)")
    ap.add_argument("--batches", type=int, default=4)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    st = torch.load(args.checkpoint, map_location="cpu", weights_only=False)
    if st.get("disc") is None:
        raise SystemExit(f"{args.checkpoint} has no discriminator (a run without L_adv, or not trained jointly)")
    cache = args.cache or st["cfg"]["data"]["cache"]
    clips = [prepare(c) for c in read_cache(cache, st["cfg"]["data"].get("train_split", "train"), mirror=False)]
    print(json.dumps(probe(st, clips, args.batches), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
