"""The model card (models/gaip.json) and the checks a model must pass before the engine runs it.

Schema: docs/dev-interfaces.md ("Model card"). `verify_model` checks, in order: both files exist, the
card parses and has a supported card_version, the .onnx file's sha256 equals the card's, onnxruntime
can open the graph, and the graph's inputs/outputs equal the card's spec and the engine's contract.
Every failure is a ModelError that says what to do; nothing runs on a model that failed a check.
"""
import hashlib
import json
from pathlib import Path

from .errors import ModelError

CARD_VERSION = 1
DEFAULT_MODEL = Path(__file__).resolve().parent.parent / "models" / "gaip.onnx"

# What the engine needs; None = dynamic axis. "joints" is optional.
CONTRACT_INPUTS = {"ori": ("float32", (None, None, 6, 3, 3)), "acc": ("float32", (None, None, 6, 3))}
CONTRACT_OUTPUTS = {"pose": ("float32", (None, None, 24, 3, 3)), "joints": ("float32", (None, None, 24, 3))}
REQUIRED_OUTPUTS = ("pose",)
# A contract: (inputs, outputs, required outputs); the pose graph's is the default, the translation
# graph has its own (gaip_blender.translation.CONTRACT).
POSE_CONTRACT = (CONTRACT_INPUTS, CONTRACT_OUTPUTS, REQUIRED_OUTPUTS)
_REQUIRED_KEYS = ("card_version", "version", "sha256", "inputs", "outputs")

_ORT_TYPES = {"tensor(float)": "float32", "tensor(double)": "float64", "tensor(float16)": "float16"}
_FIX = ("Restore the shipped files (reinstall the extension or `git checkout models/`), or export a model "
        "with `python -m models.export --checkpoint CKPT --out models/gaip.onnx`, which writes a matching card.")


def sha256_file(path, block=1 << 20):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(block), b""):
            h.update(chunk)
    return h.hexdigest()


def default_card_path(model_path):
    return Path(model_path).with_suffix(".json")


def load_card(card_path):
    card_path = Path(card_path)
    if not card_path.is_file():
        raise ModelError(f"model card {card_path} not found. {_FIX}")
    try:
        card = json.loads(card_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelError(f"model card {card_path} is not valid JSON ({exc}). {_FIX}") from None
    if not isinstance(card, dict):
        raise ModelError(f"model card {card_path} is not a JSON object. {_FIX}")
    missing = [k for k in _REQUIRED_KEYS if k not in card]
    if missing:
        raise ModelError(f"model card {card_path} lacks {', '.join(missing)}. {_FIX}")
    for kind in ("inputs", "outputs"):  # a CRC-less JSON file can hold anything (found by tamper tests)
        spec = card[kind]
        if not isinstance(spec, dict) or not all(
                isinstance(v, dict) and isinstance(v.get("shape", []), list) for v in spec.values()):
            raise ModelError(f"model card {card_path}: {kind!r} must map names to {{\"dtype\", \"shape\"}}. {_FIX}")
    if card["card_version"] != CARD_VERSION:
        raise ModelError(f"model card {card_path} has card_version {card['card_version']!r}; this version "
                         f"of GAIP Mocap reads card_version {CARD_VERSION}. Update the extension or the model.")
    return card


def graph_spec(session):
    """{'inputs': {name: {'dtype', 'shape'}}, 'outputs': {...}} of an onnxruntime session."""
    def one(args):
        return {a.name: {"dtype": _ORT_TYPES.get(a.type, a.type),
                         "shape": [d if isinstance(d, int) else str(d) for d in a.shape]} for a in args}
    return {"inputs": one(session.get_inputs()), "outputs": one(session.get_outputs())}


def _shape_matches(actual, expected):
    """An int axis must be equal; a dynamic one (None or a name) must be dynamic in the graph too."""
    if len(actual) != len(expected):
        return False
    return all((a == e) if isinstance(e, int) else not isinstance(a, int) for a, e in zip(actual, expected))


def check_spec(spec, card, where, contract=POSE_CONTRACT):
    problems = []
    inputs, outputs, required_outputs = contract
    for kind, contract, required in (("inputs", inputs, tuple(inputs)),
                                     ("outputs", outputs, required_outputs)):
        graph = spec[kind]
        carded = card.get(kind) or {}
        if set(graph) != set(carded):
            problems.append(f"graph {kind} {sorted(graph)} differ from the card's {sorted(carded)}")
        for name in required:
            if name not in graph:
                problems.append(f"graph lacks {kind[:-1]} {name!r}")
        if kind == "inputs" and set(graph) - set(contract):
            problems.append(f"graph has inputs the engine cannot feed: {sorted(set(graph) - set(contract))}")
        for name, info in graph.items():
            if name in carded and (carded[name].get("dtype") != info["dtype"]
                                   or not _shape_matches(info["shape"], carded[name].get("shape", []))):
                problems.append(f"{name}: graph {info['dtype']} {info['shape']} vs card "
                                f"{carded[name].get('dtype')} {carded[name].get('shape')}")
            if name in contract:
                dtype, shape = contract[name]
                if info["dtype"] != dtype or not _shape_matches(info["shape"], shape):
                    problems.append(f"{name}: graph {info['dtype']} {info['shape']} but the engine needs "
                                    f"{dtype} {['*' if d is None else d for d in shape]}")
    if problems:
        raise ModelError(f"{where} does not match: " + "; ".join(problems) + f". {_FIX}")


def open_session(model_path, threads=1):
    import onnxruntime as ort  # imported here so the rest of the core loads without it

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = int(threads)
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    try:
        return ort.InferenceSession(str(model_path), sess_options=opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own exception types (Fail, InvalidProtobuf, ...)
        raise ModelError(f"model {model_path} could not be opened by onnxruntime ({exc}). {_FIX}") from None


def verify_model(model_path=None, card_path=None, threads=1, contract=POSE_CONTRACT):
    """Check a model against its card and `contract` (default: the pose graph's); returns (card,
    session). Raises ModelError."""
    model_path = Path(model_path) if model_path is not None else DEFAULT_MODEL
    card_path = Path(card_path) if card_path is not None else default_card_path(model_path)
    if not model_path.is_file():
        raise ModelError(f"model file {model_path} not found. {_FIX}")
    card = load_card(card_path)
    digest = sha256_file(model_path)
    if str(card["sha256"]).lower() != digest:
        raise ModelError(f"model {model_path} has sha256 {digest[:12]}..., but its card {card_path} says "
                         f"{str(card['sha256'])[:12]}...: the file is corrupt or belongs to another card. {_FIX}")
    session = open_session(model_path, threads)
    check_spec(graph_spec(session), card, f"model {model_path} and its card {card_path}", contract)
    return card, session


def write_card(onnx_path, card_path=None, version="0.0.0", name="gaip", fps=60, **extra):
    """Write a card for an exported graph, spec and sha256 taken from the file itself."""
    onnx_path = Path(onnx_path)
    card_path = Path(card_path) if card_path is not None else default_card_path(onnx_path)
    spec = graph_spec(open_session(onnx_path))
    opset = None
    try:
        import onnx

        model = onnx.load(str(onnx_path), load_external_data=False)
        opset = next((o.version for o in model.opset_import if o.domain in ("", "ai.onnx")), None)
    except ImportError:
        pass
    card = {"card_version": CARD_VERSION, "name": name, "version": version, "onnx_file": onnx_path.name,
            "sha256": sha256_file(onnx_path), "opset": opset, "fps": fps, **spec, **extra}
    card_path.write_text(json.dumps(card, indent=2) + "\n", encoding="utf-8")
    return card
