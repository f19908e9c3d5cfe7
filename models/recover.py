"""Recover a trainable PyTorch checkpoint from a shipped lean ONNX graph (models/lean_onnx_graph.py).

    python -m models.recover --onnx models/gaip.onnx [--card models/gaip.json] [--cache cache/corpus]
                             --out models/checkpoints/gaip-1.1.0.pt

The shipped 1.1.0 was trained in a run folder that is gone (runs/ is not in git); its .onnx holds every
weight the exported function uses, but folded: each stage's input map (s-GC, Dropout, Linear) is one
affine map of [features, previous stage's GRU output, its ReLU output], and the previous stage's head
is folded into it. This inverts the folding into a CascadeRegressor that computes the same pose:
- GRUs: copied (gate order z,r,h -> r,z,n).
- s-GC: its per-node projection set to zero, so the layer is its residual (the identity); the stage's
  Linear takes the folded map. Fine-tuning can grow the s-GC back from there (its gradient is not 0).
- R_p's head (15 x 6D): out = the folded map's h-part, mid = out^+ times the r-part (exact).
- R_a's head (23 positions) and R_l's head (5 leaf positions) are not outputs of the graph; only their
  image under the next stage's Linear is. They are recovered up to that Linear's choice: mid from the
  folded maps (exact), out and its bias by least squares of the true positions on the head's input
  over training windows (what those heads were trained to predict), and the next stage's Linear
  columns solved so that the product is exactly the folded map again.
The discriminator is not in the graph: the checkpoint has none (a fine-tune starts a fresh one).
Fine-tune it with model.dropout 0: the dropout sat after the s-GC, and on the folded Linear's raw
inputs it is a different perturbation, one the weights never saw (train-mode L_rot ~80x eval's).
The report gives the parity of the recovered model's exported graph with the shipped one and the
recovered heads' position errors.
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

from .lean_onnx_graph import FEATURES, _feat_from_x, affine_map


def _initializers(model):
    from onnx import numpy_helper
    return {i.name: numpy_helper.to_array(i).astype(np.float64) for i in model.graph.initializer}


def read_lean_graph(path):
    """-> {"grus": [(W, R, B)] x 6 in graph order, "dense": [(W, b)] of the four folded maps l, a, p, rot}."""
    import onnx
    model = onnx.load(str(path))
    inits = _initializers(model)
    nodes = list(model.graph.node)
    grus = [tuple(inits[n.input[k]] for k in (1, 2, 3)) for n in nodes if n.op_type == "GRU"]
    produced_by = {o: n for n in nodes for o in n.output}
    dense = []
    for n in nodes:
        if n.op_type != "Add" or len(dense) == 4:
            continue
        src = produced_by.get(n.input[0])
        if src is None or src.op_type != "MatMul" or src.input[1] not in inits or n.input[1] not in inits:
            continue
        w = inits[src.input[1]]
        if w.ndim == 2 and w.shape[0] in (FEATURES, FEATURES + 3 * w.shape[1]) or (
                w.ndim == 2 and dense and w.shape[0] == 3 * dense[0][0].shape[1]):
            dense.append((w, inits[n.input[1]]))
    if len(grus) != 6 or len(dense) != 4:
        raise SystemExit(f"{path}: not a lean GAIP graph ({len(grus)} GRUs, {len(dense)} folded maps found)")
    return {"grus": grus, "dense": dense}


def _set(param, value):
    with torch.no_grad():
        param.copy_(torch.as_tensor(np.asarray(value), dtype=param.dtype))


def _set_gru(gru, layer, w, r, b):
    hid = gru.hidden_size
    order = np.concatenate([np.arange(hid, 2 * hid), np.arange(hid), np.arange(2 * hid, 3 * hid)])
    inv = np.argsort(order)
    for d, sfx in enumerate(("", "_reverse")):
        _set(getattr(gru, f"weight_ih_l{layer}{sfx}"), w[d][inv])
        _set(getattr(gru, f"weight_hh_l{layer}{sfx}"), r[d][inv])
        _set(getattr(gru, f"bias_ih_l{layer}{sfx}"), b[d][:3 * hid][inv])
        _set(getattr(gru, f"bias_hh_l{layer}{sfx}"), b[d][3 * hid:][inv])


def _input_maps(reg):
    """Per stage: x (81) -> the stage's flattened input with the previous head's output at 0 (F, (81, n)),
    and the columns of that input holding the previous head's output (None for R_l)."""
    s = reg.acc_scale

    def flat_l(x):
        return _feat_from_x(x, s).reshape(len(x), -1)

    def flat_a(x):
        feat = _feat_from_x(x, s)[None]
        z, = reg.inputs_a(feat, torch.zeros(1, len(x), 5, 3, dtype=x.dtype))
        return z[0].reshape(len(x), -1)

    def flat_p(x):
        feat = _feat_from_x(x, s)[None]
        trunk, pos24 = reg.inputs_p(feat, torch.zeros(1, len(x), 23, 3, dtype=x.dtype))
        return torch.cat([trunk[0].reshape(len(x), -1), pos24[0].reshape(len(x), -1)], dim=-1)

    leaf_cols = [n * 15 + 12 + k for n in range(5) for k in range(3)]       # node-major (v, 12 + 3)
    trunk_n = reg.scatter.shape[0] * 12
    pos_cols = [trunk_n + 3 + i for i in range(69)]                          # pos24 nodes 1..23
    return [(affine_map(flat_l, [FEATURES])[0], None), (affine_map(flat_a, [FEATURES])[0], leaf_cols),
            (affine_map(flat_p, [FEATURES])[0], pos_cols)]


def _stage_activations(reg, stage, pre):
    """ReLU output h and GRU output r of a stage for pre-activations pre (B, T, H)."""
    with torch.no_grad():
        h = torch.relu(pre)
        r, _ = stage.rnn(h)
    return r, h


def recover(onnx_path, cfg, clips, windows=64, window=256, seed=0):
    """-> (CascadeRegressor with the shipped weights, report dict)."""
    from .data import collate
    from .regressor import CascadeRegressor, build_model
    torch.manual_seed(seed)
    reg = build_model(cfg["model"]).double().eval()
    if not isinstance(reg, CascadeRegressor):
        raise SystemExit("only the GRU cascade is exported as a lean graph")
    g = read_lean_graph(onnx_path)
    hid = reg.r_l.rnn.hidden_size
    stages = (reg.r_l, reg.r_a, reg.r_p)
    for k, st in enumerate(stages):
        for layer in (0, 1):
            _set_gru(st.rnn, layer, *g["grus"][2 * k + layer])
        for m in st.sgc:                        # s-GC = its residual
            _set(m.proj.weight, np.zeros(tuple(m.proj.weight.shape)))
            _set(m.proj.bias, np.zeros(tuple(m.proj.bias.shape)))
    (w_l, b_l), (w_a, b_a), (w_p, b_p), (w_rot, b_rot) = g["dense"]
    maps = _input_maps(reg)
    report = {}

    # the x-part of every stage's Linear: W_fold_x = F @ M  ->  M = F^+ W_fold_x (F has full row rank on
    # what the features can reach; the residual is checked)
    inp_w = []
    for (F, cols), w_x in zip(maps, (w_l, w_a[:FEATURES], w_p[:FEATURES])):
        m = np.linalg.pinv(F) @ w_x
        report.setdefault("x_fit_max", []).append(float(np.abs(F @ m - w_x).max()))
        if cols is not None:
            m[cols] = 0.0
        inp_w.append(m)                              # (n_in, H)

    # R_p's head: rot = out(mid(r) + h); folded [r, h] -> 90 (+ an identity slot)
    w_rr, w_rh = w_rot[:2 * hid, :90], w_rot[2 * hid:, :90]
    out_p = w_rh.T                                   # (90, H)
    mid_p = np.linalg.pinv(out_p) @ w_rr.T           # (H, 2H)
    _set(reg.r_p.out.weight, out_p)
    _set(reg.r_p.out.bias, b_rot[:90])
    _set(reg.r_p.mid.weight, mid_p)
    _set(reg.r_p.mid.bias, np.zeros(hid))
    report["rot_head_fit_max"] = float(np.abs(out_p @ mid_p - w_rr.T).max())

    # data for the two hidden heads
    rng = np.random.default_rng(seed)
    pick = [(c, s) for c, clip in enumerate(clips) for s in range(0, len(clip["ori"]) - window + 1, window)]
    pick = [pick[i] for i in sorted(rng.choice(len(pick), size=min(windows, len(pick)), replace=False))]
    batch = {k: v.double() for k, v in collate(clips, pick, window).items()}
    leaf_t = batch["rel_pos"][:, :, [j - 1 for j in (20, 21, 7, 8, 15)]].reshape(len(pick), window, 15)
    pos_t = batch["rel_pos"].reshape(len(pick), window, 69)

    def x_of():
        """the lean graph's 81 features of the batch (as models.lean_onnx_graph computes them)"""
        ori, acc = batch["ori"], batch["acc"]
        root_t = ori[:, :, 5].transpose(-1, -2)
        cols = torch.cat([ori.permute(0, 1, 3, 2, 4).reshape(*ori.shape[:2], 3, 18), acc.transpose(-1, -2)], -1)
        return torch.cat([(root_t @ cols).reshape(*ori.shape[:2], 72), ori[:, :, 5].reshape(*ori.shape[:2], 9)], -1)

    x_flat = x_of()

    def hidden_head(w_fold, out_dim):
        """The next stage's folded r- and h-parts A (H, H), B (H, 2H) of a hidden head, its mid (exact) and
        the basis of what the next stage reads of the head's input."""
        w_r, w_h = w_fold[FEATURES:FEATURES + 2 * hid], w_fold[FEATURES + 2 * hid:]
        A, B = w_h.T, w_r.T                            # (H, H) = C out, (H, 2H) = C out mid
        if out_dim < hid:                              # R_l: rank 15, parametrised by the SVD
            U, S, Vt = np.linalg.svd(A)
            U, S, Vt = U[:, :out_dim], S[:out_dim], Vt[:out_dim]
            mid = Vt.T @ np.diag(1 / S) @ U.T @ B      # (H, 2H)
            basis = Vt                                 # z = basis @ u spans what the next stage reads
        else:
            mid = np.linalg.solve(A, B)
            basis = np.eye(hid)
        return A, B, mid, basis

    # stage l -> its activations
    pre_l = torch.as_tensor(x_flat.numpy() @ w_l + b_l)
    r_l, h_l = _stage_activations(reg, reg.r_l, pre_l)
    A, B, mid_l, basis = hidden_head(w_a, 15)
    u = (r_l.numpy() @ mid_l.T + h_l.numpy()).reshape(-1, hid)
    z = u @ basis.T                                    # (N, 15)
    design = np.concatenate([z, np.ones((len(z), 1))], 1)
    sol, *_ = np.linalg.lstsq(design, leaf_t.numpy().reshape(-1, 15), rcond=None)
    T, b_o = sol[:15].T, sol[15]                        # leaf = T z + b_o
    out_l = T @ basis                                  # (15, H)
    C = A @ np.linalg.pinv(out_l)                      # (H, 15): C out_l = A exactly (out_l full row rank)
    report["leaf_head_cm"] = float(100 * np.linalg.norm((design @ sol - leaf_t.numpy().reshape(-1, 15))
                                                         .reshape(-1, 5, 3), axis=-1).mean())
    report["leaf_fold_fit_max"] = float(np.abs(C @ out_l - A).max())
    _set(reg.r_l.mid.weight, mid_l)
    _set(reg.r_l.mid.bias, np.zeros(hid))
    _set(reg.r_l.out.weight, out_l)
    _set(reg.r_l.out.bias, b_o)
    m_a = inp_w[1].copy()
    m_a[maps[1][1]] = C.T
    b_inp_a = b_a - C @ b_o

    # stage a -> its activations (through the recovered pieces: exactly the folded pre_a)
    pre_a = torch.as_tensor(x_flat.numpy() @ w_a[:FEATURES] + r_l.numpy() @ w_a[FEATURES:FEATURES + 2 * hid]
                            + h_l.numpy() @ w_a[FEATURES + 2 * hid:] + b_a)
    r_a, h_a = _stage_activations(reg, reg.r_a, pre_a)
    A2, B2, mid_a, _ = hidden_head(w_p, 69)
    u2 = (r_a.numpy() @ mid_a.T + h_a.numpy()).reshape(-1, hid)
    design2 = np.concatenate([u2, np.ones((len(u2), 1))], 1)
    sol2, *_ = np.linalg.lstsq(design2, pos_t.numpy().reshape(-1, 69), rcond=None)
    out_a, b_o2 = sol2[:hid].T, sol2[hid]              # (69, H)
    D = A2 @ np.linalg.pinv(out_a)                     # (H, 69): D out_a = A2 (out_a full column rank)
    report["pos_head_cm"] = float(100 * np.linalg.norm((design2 @ sol2 - pos_t.numpy().reshape(-1, 69))
                                                        .reshape(-1, 23, 3), axis=-1).mean())
    report["pos_fold_fit_max"] = float(np.abs(D @ out_a - A2).max())
    _set(reg.r_a.mid.weight, mid_a)
    _set(reg.r_a.mid.bias, np.zeros(hid))
    _set(reg.r_a.out.weight, out_a)
    _set(reg.r_a.out.bias, b_o2)
    m_p = inp_w[2].copy()
    m_p[maps[2][1]] = D.T
    b_inp_p = b_p - D @ b_o2

    _set(reg.r_l.inp.weight, inp_w[0].T)
    _set(reg.r_l.inp.bias, b_l)
    _set(reg.r_a.inp.weight, m_a.T)
    _set(reg.r_a.inp.bias, b_inp_a)
    _set(reg.r_p.inp.weight, m_p.T)
    _set(reg.r_p.inp.bias, b_inp_p)
    return reg.float(), report


def graph_parity(reg, onnx_path, clips, opset, frames=600):
    """Max |pose difference| between the recovered model's lean graph and the shipped graph (real input)."""
    import onnxruntime as ort

    from .lean_onnx_graph import build_model as lean_build
    sess_a = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    sess_b = ort.InferenceSession(lean_build(reg.eval(), opset).SerializeToString(),
                                  providers=["CPUExecutionProvider"])
    worst = 0.0
    for clip in clips[:3]:
        feed = {"ori": clip["ori"][None, :frames].astype(np.float32), "acc": clip["acc"][None, :frames].astype(np.float32)}
        pa, pb = sess_a.run(["pose"], feed)[0], sess_b.run(["pose"], feed)[0]
        worst = max(worst, float(np.abs(pa - pb).max()))
    return worst


def main(argv=None):
    from .data import prepare, read_cache
    ap = argparse.ArgumentParser(prog="python -m models.recover", description=__doc__.split("\n")[0])
    ap.add_argument("--onnx", default="models/gaip.onnx")
    ap.add_argument("--card", help="model card (default: ONNX with .json); its training.config is used")
    ap.add_argument("--cache", default="cache/corpus", help="corpus cache: train windows for the hidden heads")
    ap.add_argument("--out", required=True, help="checkpoint to write (train.init_from can start from it)")
    args = ap.parse_args(argv)
    card = json.loads(Path(args.card or Path(args.onnx).with_suffix(".json")).read_text())
    cfg = card["training"]["config"]
    torch.set_num_threads(int(cfg.get("threads", 2)))
    train = [prepare(c) for c in read_cache(args.cache, cfg["data"].get("train_split", "train"))]
    reg, report = recover(args.onnx, cfg, train)
    val = [prepare(c) for c in read_cache(args.cache, cfg["data"].get("val_split", "val"))]
    report["graph_parity_max"] = graph_parity(reg, args.onnx, val, int(card.get("opset", 17)))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"cfg": cfg, "step": 0, "model": reg.state_dict(), "disc": None,
                "recovered_from": {"onnx": str(args.onnx), "version": card.get("version"),
                                   "sha256": card.get("sha256"), "report": report}}, out)
    print(json.dumps({"out": str(out), "version": card.get("version"), **report}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
