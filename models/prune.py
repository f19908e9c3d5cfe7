"""Narrow a trained GRU cascade to a smaller hidden width, as the starting point of a fine-tune.

    python -m models.prune --checkpoint runs/cpu/best.pt --hidden 48 --out runs/cpu48p/init.pt

Why: the engine's offline speed against PyTorch grows as the GRUs get narrower (onnxruntime's GRU is
compute-bound at width 64, PyTorch's cost is per step), but a narrow model trained from scratch in the
same time is less accurate. Keeping the most used units of a trained model and fine-tuning it keeps
most of what the wide model learned. Per stage there are five unit sets: the stream the Linear before
the GRUs writes and the residual reads (inp / mid / out), and each GRU layer's hidden units per
direction. A unit's score is the std of its activation over a batch of training windows times the norm
of the weights that read it; the top `hidden` units of each set are kept, every weight sliced to them.
models.train does this itself when its config has train.init_prune_from (then it starts from the
pruned weights instead of at random).
"""
import argparse
import copy
import sys

import torch
from torch import nn

from .regressor import CascadeRegressor, Stage, build_model


def _layer_gru(rnn, layer):
    """A 1-layer bidirectional GRU holding layer `layer` of rnn (to see that layer's outputs)."""
    g = nn.GRU(rnn.input_size if layer == 0 else 2 * rnn.hidden_size, rnn.hidden_size, num_layers=1,
               bidirectional=True, batch_first=True)
    for sfx in ("", "_reverse"):
        for k in ("weight_ih", "weight_hh", "bias_ih", "bias_hh"):
            getattr(g, f"{k}_l0{sfx}").data.copy_(getattr(rnn, f"{k}_l{layer}{sfx}").data)
    return g


def _top(score, keep):
    return torch.sort(torch.topk(score, keep).indices).values


def _gates(units, hid):
    """Rows of the (3H, .) gate blocks that belong to `units`."""
    return torch.cat([g * hid + units for g in range(3)])


@torch.no_grad()
def stage_units(stage, inputs, keep):
    """Unit sets of one Stage from its activations on `inputs` (the Stage's forward arguments)."""
    hid = stage.rnn.hidden_size
    h = torch.relu(stage.pre(*inputs))
    y1, _ = _layer_gru(stage.rnn, 0)(h)
    y2, _ = stage.rnn(h)
    s = stage.mid(y2) + h
    std = lambda a: a.reshape(-1, a.shape[-1]).std(dim=0)          # noqa: E731
    col = lambda w: w.norm(dim=0)                                  # noqa: E731
    r = stage.rnn
    stream = std(h) * (col(r.weight_ih_l0) + col(r.weight_ih_l0_reverse)) + std(s) * col(stage.out.weight)
    units = {"stream": _top(stream, keep)}
    for layer, y in ((0, y1), (1, y2)):
        for d, sfx in enumerate(("", "_reverse")):
            ya = y[..., d * hid:(d + 1) * hid]
            reads = col(getattr(r, f"weight_hh_l{layer}{sfx}"))
            if layer == 0:
                reads = reads + (col(r.weight_ih_l1) + col(r.weight_ih_l1_reverse))[d * hid:(d + 1) * hid]
            else:
                reads = reads + col(stage.mid.weight)[d * hid:(d + 1) * hid]
            units[(layer, d)] = _top(std(ya) * reads, keep)
    return units


@torch.no_grad()
def copy_stage(src, dst, units):
    hid = src.rnn.hidden_size
    dst.sgc.load_state_dict(src.sgc.state_dict())
    u = units["stream"]
    dst.inp.weight.copy_(src.inp.weight[u])
    dst.inp.bias.copy_(src.inp.bias[u])
    for layer in (0, 1):
        for d, sfx in enumerate(("", "_reverse")):
            keep = units[(layer, d)]
            rows = _gates(keep, hid)
            cols = u if layer == 0 else torch.cat([units[(0, 0)], hid + units[(0, 1)]])
            name = lambda k: f"{k}_l{layer}{sfx}"                   # noqa: E731
            getattr(dst.rnn, name("weight_ih")).copy_(getattr(src.rnn, name("weight_ih"))[rows][:, cols])
            getattr(dst.rnn, name("weight_hh")).copy_(getattr(src.rnn, name("weight_hh"))[rows][:, keep])
            getattr(dst.rnn, name("bias_ih")).copy_(getattr(src.rnn, name("bias_ih"))[rows])
            getattr(dst.rnn, name("bias_hh")).copy_(getattr(src.rnn, name("bias_hh"))[rows])
    mid_cols = torch.cat([units[(1, 0)], hid + units[(1, 1)]])
    dst.mid.weight.copy_(src.mid.weight[u][:, mid_cols])
    dst.mid.bias.copy_(src.mid.bias[u])
    dst.out.weight.copy_(src.out.weight[:, u])
    dst.out.bias.copy_(src.out.bias)


@torch.no_grad()
def prune(src, model_cfg, ori, acc):
    """A model built from model_cfg (a narrower hidden, otherwise src's design) with src's most used
    units; ori (B,T,6,3,3), acc (B,T,6,3) float32 tensors: training windows that score the units."""
    if not isinstance(src, CascadeRegressor) or not all(
            isinstance(s, Stage) and isinstance(s.rnn, nn.GRU) for s in (src.r_l, src.r_a, src.r_p)):
        raise ValueError("pruning needs a GRU cascade (arch gaip)")
    dst = build_model(model_cfg)
    keep = dst.r_l.rnn.hidden_size
    if keep > src.r_l.rnn.hidden_size:
        raise ValueError(f"hidden {keep} is wider than the source's {src.r_l.rnn.hidden_size}")
    if abs(dst.acc_scale - src.acc_scale) > 1e-12:
        raise ValueError("the pruned model must keep the source's acc_scale")
    src = copy.deepcopy(src).eval()
    feat = src.features(ori, acc)
    leaf = src.stage_l(feat)
    pos = src.stage_a(feat, leaf)
    for name, inputs in (("r_l", (feat,)), ("r_a", src.inputs_a(feat, leaf)), ("r_p", src.inputs_p(feat, pos))):
        units = stage_units(getattr(src, name), inputs, keep)
        copy_stage(getattr(src, name), getattr(dst, name), units)
    return dst


def prune_checkpoint(path, model_cfg, ori, acc):
    """(pruned regressor, discriminator state or None) from a models.train checkpoint."""
    st = torch.load(path, map_location="cpu", weights_only=False)
    src = build_model(st["cfg"]["model"])
    src.load_state_dict(st["model"])
    return prune(src, model_cfg, ori, acc), st.get("disc")


def scoring_windows(cfg, clips, count=32):
    """Training windows that score the units: the first `count` of a sampler seeded apart from training."""
    from .data import WindowSampler
    sampler = WindowSampler(clips, cfg["data"]["window"], cfg["data"]["step"], count, cfg["seed"] + 7919)
    batch = sampler.next()
    return batch["ori"].float(), batch["acc"].float()


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m models.prune", description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--hidden", type=int, required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--cache", help="corpus cache for the scoring windows (default: the checkpoint's)")
    args = ap.parse_args(argv)
    from pathlib import Path

    from .data import prepare, read_cache
    st = torch.load(args.checkpoint, map_location="cpu", weights_only=False)
    cfg = copy.deepcopy(st["cfg"])
    cfg["model"]["hidden"] = args.hidden
    clips = [prepare(c) for c in read_cache(args.cache or cfg["data"]["cache"], cfg["data"]["train_split"])]
    ori, acc = scoring_windows(cfg, clips)
    model, disc = prune_checkpoint(args.checkpoint, cfg["model"], ori, acc)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    torch.save({"cfg": cfg, "model": model.state_dict(), "disc": disc, "pruned_from": str(args.checkpoint)},
               args.out)
    print(f"wrote {args.out}: hidden {st['cfg']['model']['hidden']} -> {args.hidden}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
