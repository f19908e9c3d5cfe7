"""The root translation part of `python -m gaip_blender evaluate`: per-sequence entries, the JSON's
aggregate keys and the printed table (metrics: mocap_data.translation_metrics).

Per sequence: root_err_cm, drift_pct, foot_skate_cm_s of the engine's translation (None when the model
has no translation model or the source no ground-truth translation) and the same three for the two
baselines under "baselines": "inplace" (the root never moves) and "acc_integration" (the pelvis
sensor's acceleration integrated twice from rest). The result JSON gets the three keys beside today's
under "metrics", the baselines' aggregates under "baselines", and "translation" (which model, or why
none).
"""
from gaip_mocap.mocap_data import translation_metrics as TM

LABELS = {"root_err_cm": "Root err (cm)", "drift_pct": "Drift (% dist)", "foot_skate_cm_s": "Foot skate (cm/s)"}
METHOD_LABELS = {"estimate": "estimate", "inplace": "baseline: in place",
                 "acc_integration": "baseline: acc integrated"}


def sequence_entry(sol, acc, gt_pose, gt_trans, fps):
    """Keys to add to one sequence's entry."""
    empty = {k: None for k in TM.KEYS}
    if gt_trans is None or sol.joints is None:
        return {**empty, "baselines": {b: dict(empty) for b in TM.BASELINES}}
    true = TM.true_world_joints(gt_pose, gt_trans)
    m = TM.with_baselines(sol.trans, sol.joints, acc, true, fps)
    return {**(m["estimate"] or empty), "baselines": {b: m[b] for b in TM.BASELINES}}


def add_to_result(result, per_seq, engine):
    """Aggregates into result["metrics"] (three more keys), result["baselines"], result["translation"]."""
    result["metrics"].update({k: _plain(v) for k, v in TM.aggregate(per_seq).items()})
    result["baselines"] = {b: {k: _plain(v) for k, v in TM.aggregate([s["baselines"][b] for s in per_seq]).items()}
                           for b in TM.BASELINES}
    tm = engine.translation
    result["translation"] = {"model": None if tm is None else str(tm.path),
                             "version": None if tm is None else tm.card.get("version"),
                             "note": engine.translation_note}
    return result


def _plain(agg):
    return None if agg is None else {"mean": agg["mean"], "std": agg["std"], "sequences": agg["sequences"]}


def format_table(result):
    """Rows: the estimate and the two baselines; columns: the three metrics (mean ± std)."""
    def cell(a):
        return f"{'n/a':>18}" if a is None else f"{a['mean']:>9.2f} ± {a['std']:<6.2f}"
    rows = [("estimate", result["metrics"])] + [(b, result["baselines"][b]) for b in TM.BASELINES]
    head = f"{'root translation':<26}" + "".join(f"{LABELS[k]:>20}" for k in TM.KEYS)
    lines = [head, "-" * len(head)]
    for name, agg in rows:
        lines.append(f"{METHOD_LABELS[name]:<26}" + "".join(f"  {cell(agg.get(k))}" for k in TM.KEYS))
    tr = result["translation"]
    lines.append(f"translation model {tr['model']} {tr['version']}" if tr["model"] else
                 f"no root translation: {tr['note']}")
    lines.append("root err: 10-s windows aligned at their start; drift: end error / distance travelled; "
                 "foot skate: predicted minus true foot speed while the foot is on the ground")
    return "\n".join(lines)
