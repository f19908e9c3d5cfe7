"""No path in the product unpickles user files without restriction.

An AST scan of the extension's source (gaip_blender/, operators/, ui/, __init__.py). Refused:
pickle/cPickle/_pickle/dill/cloudpickle load(s) and Unpickler(...), joblib.load, pandas.read_pickle,
torch.load, shelve.open, marshal.load(s), numpy.load with allow_pickle not literally False, and any
Unpickler subclass that does not override find_class with a function that can refuse (raises).
Aliases (`import pickle as p`, `from pickle import loads`) are followed. The scanner is itself tested
on planted snippets, so a scanner that sees nothing cannot pass.
"""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PRODUCT = [ROOT / "gaip_blender", ROOT / "operators", ROOT / "ui", ROOT / "__init__.py"]
PICKLE_MODULES = {"pickle", "cPickle", "_pickle", "dill", "cloudpickle"}
UNSAFE = {(m, f) for m in PICKLE_MODULES for f in ("load", "loads", "Unpickler")} | {
    ("joblib", "load"), ("pandas", "read_pickle"), ("torch", "load"), ("shelve", "open"),
    ("marshal", "load"), ("marshal", "loads")}
NUMPY_LOADERS = {("numpy", "load")}


def _aliases(tree):
    """local name -> dotted origin ("p" -> "pickle", "loads" -> "pickle.loads")."""
    out = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                out[a.asname or a.name.split(".")[0]] = a.name if a.asname else a.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for a in node.names:
                out[a.asname or a.name] = f"{node.module}.{a.name}"
    return out


def _dotted(node, aliases):
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if not isinstance(node, ast.Name):
        return None
    parts.append(aliases.get(node.id, node.id))
    return ".".join(reversed(parts))


def _split(dotted):
    mod, _, name = dotted.rpartition(".")
    return mod.split(".")[0], name


def _restricting_find_class(cls):
    for item in cls.body:
        if isinstance(item, ast.FunctionDef) and item.name == "find_class":
            return any(isinstance(n, ast.Raise) for n in ast.walk(item))
    return False


def scan_source(text, filename="<src>"):
    """List of 'file:line: what' for every unrestricted unpickling in a module's source."""
    tree = ast.parse(text, filename)
    aliases = _aliases(tree)
    problems = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ClassDef):
            bases = [_dotted(b, aliases) for b in node.bases]
            if any(b and _split(b) in UNSAFE and b.endswith("Unpickler") for b in bases):
                if not _restricting_find_class(node):
                    problems.append(f"{filename}:{node.lineno}: Unpickler subclass {node.name} without a "
                                    "find_class that refuses")
            continue
        if not isinstance(node, ast.Call):
            continue
        name = _dotted(node.func, aliases)
        if not name or "." not in name:
            continue
        key = _split(name)
        if key in UNSAFE:
            problems.append(f"{filename}:{node.lineno}: {name}(...)")
        elif key in NUMPY_LOADERS or name in ("np.load", "numpy.load"):
            allow = next((k.value for k in node.keywords if k.arg == "allow_pickle"), None)
            if allow is not None and not (isinstance(allow, ast.Constant) and allow.value is False):
                problems.append(f"{filename}:{node.lineno}: {name}(allow_pickle={ast.unparse(allow)})")
    return problems


def product_files():
    for p in PRODUCT:
        if p.is_file():
            yield p
        elif p.is_dir():
            yield from sorted(q for q in p.rglob("*.py") if "__pycache__" not in q.parts)


def test_product_source_has_no_unrestricted_unpickling():
    files = list(product_files())
    assert len(files) > 30
    problems = [msg for f in files for msg in scan_source(f.read_text(encoding="utf-8"), f.relative_to(ROOT))]
    assert not problems, "unrestricted unpickling in the product:\n" + "\n".join(problems)


def test_the_dip_reader_is_the_restricted_kind():
    text = (ROOT / "gaip_blender" / "importers" / "dip_pkl.py").read_text(encoding="utf-8")
    assert "class RestrictedUnpickler(pickle.Unpickler)" in text and not scan_source(text)


@pytest.mark.parametrize("snippet", [
    "import pickle\npickle.load(open('x', 'rb'))",
    "import pickle as p\np.loads(b'')",
    "from pickle import loads\nloads(b'')",
    "from pickle import Unpickler as U\nU(f).load()",
    "import _pickle\n_pickle.loads(b'')",
    "import numpy as np\nnp.load('x.npy', allow_pickle=True)",
    "import numpy\nflag = True\nnumpy.load('x.npy', allow_pickle=flag)",
    "import pickle\nclass U(pickle.Unpickler):\n    pass\n",
    "import pickle\nclass U(pickle.Unpickler):\n    def find_class(self, m, n):\n        return super().find_class(m, n)\n",
    "import torch\ntorch.load('model.pt')",
    "import joblib\njoblib.load('x')",
])
def test_scanner_finds_planted_unpickling(snippet):
    assert scan_source(snippet)


@pytest.mark.parametrize("snippet", [
    "import numpy as np\nnp.load('x.npz', allow_pickle=False)",
    "import numpy as np\nnp.load('x.npz')",
    "import pickle\npickle.dumps({})",
    "import pickle\nclass U(pickle.Unpickler):\n    def find_class(self, m, n):\n        raise ValueError(m)\n",
])
def test_scanner_accepts_safe_code(snippet):
    assert not scan_source(snippet)
