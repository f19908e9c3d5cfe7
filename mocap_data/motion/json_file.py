"""One JSON document from a file, every failure an InputError naming it (skeleton maps, skeleton.json)."""
import json
from pathlib import Path

from gaip_mocap.gaip_blender.errors import InputError


def read_json(path, what=None):
    """The parsed document; `what` ("skeleton map") names the file in the messages."""
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(f"cannot read{' ' + what if what else ''}: {exc.strerror}", path=path) from None
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON: {exc.msg}", path=path, line=exc.lineno) from None
    except UnicodeDecodeError as exc:
        raise InputError(f"not UTF-8 text ({exc.reason})", path=path) from None
    except RecursionError:  # json nests one Python frame per level: 200,000 levels is no document of ours
        raise InputError(f"nested too deeply to be a {what or 'file we read'}", path=path) from None
