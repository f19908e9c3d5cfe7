"""A copy of the shipped translation pair with its card's fusion block edited, for the tests of the card's
settings (each refused value names its key; a card without a key measures as before)."""
import json
import shutil
from pathlib import Path

MODELS = Path(__file__).resolve().parents[2] / "models"


def translation_with(folder, drop=(), **fusion):
    """translation.onnx and translation.json copied into `folder` (made if missing), the card's fusion block
    with `fusion` set and the keys in `drop` taken out -> the copied .onnx path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for name in ("translation.onnx", "translation.json"):
        shutil.copyfile(MODELS / name, folder / name)
    card = folder / "translation.json"
    data = json.loads(card.read_text())
    for key in drop:
        data["fusion"].pop(key, None)
    data["fusion"].update(fusion)
    card.write_text(json.dumps(data))
    return folder / "translation.onnx"
