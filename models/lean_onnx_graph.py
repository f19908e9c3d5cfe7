"""The inference graph of a GRU cascade written directly as a small ONNX graph (same function as
models/graph.InferenceGraph, same weights, about a third of the nodes).

Why: onnxruntime's cost outside the GRUs is per node and per item, not per FLOP. The torch export
carries ~240 nodes after onnxruntime's own optimisation, most of them shape plumbing for dynamic B and
T (Shape/Gather/Unsqueeze/Concat -> Reshape), and batched 3x3 MatMuls that run one small matrix at a
time. Here every reshape uses a constant shape with 0 ("copy this axis"), the GRUs run time-major
between one transpose in and one out, and every chain of linear maps is folded into one MatMul:
  - the normalisation is one 3x3 @ 3x24 MatMul a frame, R_root^T [R_0..R_5 | a_0..a_5], plus R_root
    (81 numbers); each stage's input (s-GC of its branches, the previous stage's mid/out head, the
    Linear before the ReLU) is affine in [features, previous stage's GRU output, previous stage's
    ReLU output], so it is one MatMul + Add, its matrix read off the float64 torch modules (affine_map);
  - the per-joint products (cross product, parent^T @ global) are large GEMMs with 0/1 selection
    matrices; a 16th rotation slot with zero weights and the identity's 6D as bias is exactly the
    identity after Gram-Schmidt and stands in for the root parent and the ignored joints;
  - FK positions are linear in the rotation matrices: one MatMul, then the root rotation.
The 6D -> matrix step follows models/fk_torch.py. Parity with the torch graph is checked by
models.export (> 1e-4 fails the export) and tests/core/test_model_lean_graph.py.
"""
import copy

import numpy as np
import torch

from gaip_mocap.gaip_blender import skeleton as S

from .fk_torch import positions, trunk_to_full_global

FEATURES = 81  # R_root^T [R_0..R_5 | a_0..a_5] (3x24: node 5's R^T R unused) | R_root (9)
SLOTS = 16     # the 15 reduced joints + a constant identity rotation (slot 15)
EPS = 1e-8     # fk_torch._normalize
IDENTITY_6D = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0]


def supports(regressor):
    from .regressor import CascadeRegressor
    return isinstance(regressor, CascadeRegressor) and all(
        isinstance(s.rnn, torch.nn.GRU) and s.rnn.bidirectional and s.rnn.batch_first
        for s in (regressor.r_l, regressor.r_a, regressor.r_p))


# -- affine maps read off the torch modules ------------------------------------------------------
def affine_map(fn, dims):
    """fn(*parts) -> (N, out) is affine in the concatenated parts (each (N, d)); returns W (sum d, out),
    b (out,) in float64 such that fn(x) = x @ W + b."""
    total = sum(dims)
    basis = torch.cat([torch.zeros(1, total, dtype=torch.float64), torch.eye(total, dtype=torch.float64)])
    parts = torch.split(basis, list(dims), dim=1)
    with torch.no_grad():
        out = fn(*parts)
    b = out[0]
    return (out[1:] - b).numpy(), b.numpy()


def _feat_from_x(x, acc_scale):
    """Our 81 features -> the regressor's (N, 6, 12) normalised features (models/normalisation.py)."""
    n = x.shape[0]
    f = x[:, :72].reshape(n, 3, 24)                                   # [a, i * 3 + b | 18 + i]
    rel = f[:, :, :18].reshape(n, 3, 6, 3).permute(0, 2, 1, 3).reshape(n, 6, 9)
    u = f[:, :, 18:].permute(0, 2, 1)                                 # (n, 6, 3): R^T a_i
    root = x[:, 72:81]
    acc = torch.cat([u[:, :5] - u[:, 5:6], u[:, 5:6]], dim=1) * acc_scale
    rot = torch.cat([rel[:, :5], root[:, None]], dim=1)
    return torch.cat([acc, rot], dim=-1)


def _stage_head(stage, r, h):
    return stage.out(stage.mid(r) + h)


def folded_maps(regressor):
    """Affine maps (W, b) float64: 'l' x -> pre_l; 'a' [x, r_l, h_l] -> pre_a; 'p' [x, r_a, h_a] -> pre_p;
    'rot' [r_p, h_p] -> rot6d (90)."""
    reg = copy.deepcopy(regressor).double().eval()
    hid = reg.r_l.rnn.hidden_size
    s = reg.acc_scale

    def pre_l(x):
        return reg.r_l.pre(_feat_from_x(x, s)[None])[0]

    def pre_a(x, r, h):
        leaf = _stage_head(reg.r_l, r[None], h[None]).reshape(1, -1, 5, 3)
        return reg.r_a.pre(*reg.inputs_a(_feat_from_x(x, s)[None], leaf))[0]

    def pre_p(x, r, h):
        pos = _stage_head(reg.r_a, r[None], h[None]).reshape(1, -1, 23, 3)
        return reg.r_p.pre(*reg.inputs_p(_feat_from_x(x, s)[None], pos))[0]

    def rot(r, h):      # + slot 15: weights 0, bias the 6D of the identity -> exactly I after Gram-Schmidt
        d6 = _stage_head(reg.r_p, r[None], h[None])[0]
        return torch.cat([d6, torch.tensor(IDENTITY_6D, dtype=d6.dtype).expand(len(d6), 6)], dim=1)

    return {"l": affine_map(pre_l, [FEATURES]),
            "a": affine_map(pre_a, [FEATURES, 2 * hid, hid]),
            "p": affine_map(pre_p, [FEATURES, 2 * hid, hid]),
            "rot": affine_map(rot, [2 * hid, hid])}


def fk_map():
    """(144, 72) K, (72,) c: joint positions (24x3, root-relative, root-oriented) = Mt_flat @ K + c, where
    Mt_flat holds the 16 slots' root-relative rotations transposed (columns as rows; slot 15 unused)."""
    def fn(mt):
        g = mt[:, :135].reshape(-1, 15, 3, 3).transpose(-1, -2)
        return positions(trunk_to_full_global(g)).reshape(-1, 72)
    return affine_map(fn, [SLOTS * 9])     # fk_torch casts its offsets to the input's dtype (float64)


def gru_weights(gru, layer):
    """torch GRU layer -> ONNX W (2,3H,in), R (2,3H,H), B (2,6H): gates r,z,n -> z,r,h."""
    hid = gru.hidden_size
    order = np.concatenate([np.arange(hid, 2 * hid), np.arange(hid), np.arange(2 * hid, 3 * hid)])
    w, r, b = [], [], []
    for sfx in ("", "_reverse"):
        p = {k: getattr(gru, f"{k}_l{layer}{sfx}").detach().double().numpy()
             for k in ("weight_ih", "weight_hh", "bias_ih", "bias_hh")}
        w.append(p["weight_ih"][order])
        r.append(p["weight_hh"][order])
        b.append(np.concatenate([p["bias_ih"][order], p["bias_hh"][order]]))
    return np.stack(w), np.stack(r), np.stack(b)


# -- the ONNX graph ------------------------------------------------------------------------------
class _Builder:
    def __init__(self):
        self.nodes, self.inits, self._n = [], [], 0

    def const(self, value, dtype=np.float32, name=None):
        from onnx import numpy_helper
        self._n += 1
        name = name or f"c{self._n}"
        self.inits.append(numpy_helper.from_array(np.asarray(value, dtype=dtype), name))
        return name

    def ints(self, *v):
        return self.const(list(v), np.int64)

    def op(self, op_type, *inputs, outputs=1, **attrs):
        from onnx import helper
        self._n += 1
        outs = [f"{op_type.lower()}{self._n}_{k}" for k in range(outputs)] if isinstance(outputs, int) else outputs
        self.nodes.append(helper.make_node(op_type, list(inputs), outs, name=f"n{self._n}_{op_type}", **attrs))
        return outs[0] if len(outs) == 1 else outs


def _gru_layer(g, x, gru, layer):
    w, r, b = gru_weights(gru, layer)
    y = g.op("GRU", x, g.const(w), g.const(r), g.const(b), hidden_size=gru.hidden_size,
             direction="bidirectional", linear_before_reset=1)              # (T, 2, B, H)
    return g.op("Reshape", g.op("Transpose", y, perm=[0, 2, 1, 3]), g.ints(0, 0, -1))  # (T, B, 2H)


def _dense(g, x, wb, relu=False):
    w, b = wb
    y = g.op("Add", g.op("MatMul", x, g.const(w)), g.const(b))
    return g.op("Relu", y) if relu else y


def _sum3(g, v):
    """Sum over the last axis (3), repeated 3 times: x @ ones(3, 3). Keeps the following elementwise
    ops same-shaped (onnxruntime broadcasts (..., 1) against (..., 3) an element at a time)."""
    return g.op("MatMul", v, g.const(np.ones((3, 3))))


def _normalize(g, v):
    norm = g.op("Sqrt", _sum3(g, g.op("Mul", v, v)))
    return g.op("Div", v, g.op("Max", norm, g.const(EPS)))


def _selection(rows, picks):
    """(rows, len(picks)) 0/1 matrix: x @ it = x[..., picks]."""
    m = np.zeros((rows, len(picks)))
    m[picks, np.arange(len(picks))] = 1.0
    return m


def _parent_slots():
    """For each reduced joint: slot (0..14) of its parent among the reduced joints, or -1 if the
    parent is the root (then its local rotation is its root-relative global one)."""
    red = list(S.REDUCED_JOINTS)
    out = []
    for j in red:
        p = int(S.PARENTS[j])
        while p != 0 and p not in red:
            p = int(S.PARENTS[p])
        out.append(-1 if p == 0 else red.index(p))
    return out


def build_model(regressor, opset):
    """onnx.ModelProto with inputs ori, acc and outputs pose, joints (models/export.IO_SPEC)."""
    from onnx import TensorProto, helper
    maps = folded_maps(regressor)
    g = _Builder()
    # features (B, T, 81): one 3x3 @ 3x24 MatMul a frame (batched tiny MatMuls cost per item)
    root = g.op("Reshape", g.op("Slice", "ori", g.ints(5), g.ints(6), g.ints(2)), g.ints(0, 0, 3, 3))
    root_t = g.op("Transpose", root, perm=[0, 1, 3, 2])
    cols = g.op("Concat", g.op("Reshape", g.op("Transpose", "ori", perm=[0, 1, 3, 2, 4]), g.ints(0, 0, 3, 18)),
                g.op("Transpose", "acc", perm=[0, 1, 3, 2]), axis=3)               # (B,T,3,24)
    x = g.op("Concat", g.op("Reshape", g.op("MatMul", root_t, cols), g.ints(0, 0, 72)),
             g.op("Reshape", root, g.ints(0, 0, 9)), axis=2)
    x = g.op("Transpose", x, perm=[1, 0, 2])                                       # time-major
    # the three stages
    h = _dense(g, x, maps["l"], relu=True)
    r = _gru_layer(g, _gru_layer(g, h, regressor.r_l.rnn, 0), regressor.r_l.rnn, 1)
    for key, stage in (("a", regressor.r_a), ("p", regressor.r_p)):
        h = _dense(g, g.op("Concat", x, r, h, axis=2), maps[key], relu=True)
        r = _gru_layer(g, _gru_layer(g, h, stage.rnn, 0), stage.rnn, 1)
    d6 = _dense(g, g.op("Concat", r, h, axis=2), maps["rot"])                      # (T,B,90)
    d6 = g.op("Reshape", g.op("Transpose", d6, perm=[1, 0, 2]), g.ints(0, 0, SLOTS, 6))
    # 6D -> matrix (Gram-Schmidt, fk_torch.sixd_to_matrix)
    a1, a2 = g.op("Split", d6, g.ints(3, 3), axis=3, outputs=2)
    b1 = _normalize(g, a1)
    dot = _sum3(g, g.op("Mul", b1, a2))
    b2 = _normalize(g, g.op("Sub", a2, g.op("Mul", dot, b1)))
    c = g.op("Concat", b1, b2, axis=3)
    # tiny per-joint products as large GEMMs with 0/1 selection matrices (exact: x * 1 + 0 terms);
    # onnxruntime runs batched 3x3 MatMuls and last-axis Gathers an item at a time
    prod = g.op("Mul", g.op("MatMul", c, g.const(_selection(6, [1, 2, 0, 2, 0, 1]))),
                g.op("MatMul", c, g.const(_selection(6, [5, 3, 4, 4, 5, 3]))))
    b3 = g.op("MatMul", prod, g.const(np.concatenate([np.eye(3), -np.eye(3)])))   # b1 x b2
    mt9 = g.op("Concat", c, b3, axis=3)          # (B,T,16,9): row c of G^T = column c of G, G[r][c]
    # local rotations L = P^T G (P the parent's G; the identity slot for the root and for slot 15 itself)
    parent = g.op("Gather", mt9, g.ints(*[15 if q < 0 else q for q in _parent_slots()], 15), axis=2)
    ijk = [(i, j, k) for i in range(3) for j in range(3) for k in range(3)]
    sel_p = _selection(9, [3 * i + k for i, j, k in ijk])       # P^T[i][k] = Mt_parent[3 i + k]
    sel_g = _selection(9, [3 * j + k for i, j, k in ijk])       # G[k][j] = Mt[3 j + k]
    sums = np.zeros((27, 9))
    sums[np.arange(27), [3 * i + j for i, j, k in ijk]] = 1.0
    local = g.op("MatMul", g.op("Mul", g.op("MatMul", parent, g.const(sel_p)), g.op("MatMul", mt9, g.const(sel_g))),
                 g.const(sums))                                                  # (B,T,16,9) row-major
    # pose: root = pelvis sensor, reduced joints their L, ignored joints slot 15 (exactly identity)
    red = list(S.REDUCED_JOINTS)
    pick = [0 if j == 0 else 1 + (red.index(j) if j in red else 15) for j in range(24)]
    pose9 = g.op("Gather", g.op("Concat", g.op("Reshape", root, g.ints(0, 0, 1, 9)), local, axis=2),
                 g.ints(*pick), axis=2)
    g.op("Reshape", pose9, g.ints(0, 0, 24, 3, 3), outputs=["pose"])
    # joints: FK positions (linear in G), then the root rotation
    pos = g.op("Reshape", _dense(g, g.op("Reshape", mt9, g.ints(0, 0, SLOTS * 9)), fk_map()), g.ints(0, 0, 24, 3))
    g.op("MatMul", pos, root_t, outputs=["joints"])

    def io(name, *dims):
        return helper.make_tensor_value_info(name, TensorProto.FLOAT, ["B", "T", *dims])
    graph = helper.make_graph(g.nodes, "gaip_lean", [io("ori", 6, 3, 3), io("acc", 6, 3)],
                              [io("pose", 24, 3, 3), io("joints", 24, 3)], initializer=g.inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", opset)],
                              producer_name="models.lean_onnx_graph")
    model.ir_version = 8
    return model
