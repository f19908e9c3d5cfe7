"""Source folder, subject and licence of a clip (from the corpus' SOURCES.md)."""
import re
from dataclasses import dataclass
from pathlib import Path

from .framerate import corpus_folder

CMU_LICENCE = ("CMU Graphics Lab Motion Capture Database (mocap.cs.cmu.edu, NSF EIA-0196217): free for "
               "research and commercial use; may ship in products, not be resold")
HDM05_LICENCE = ("HDM05 (Mueller, Roeder, Clausen, Eberhardt, Krueger, Weber, Universitaet Bonn 2007): "
                 "CC BY-SA 3.0")
LICENCES = {"cmu-cc": CMU_LICENCE, "cmu-daz/salsa": CMU_LICENCE, "cmu-daz/indian": CMU_LICENCE,
            "cmu-expmap": CMU_LICENCE + " (via MIT-licensed repository)",
            "cmu-deepmimic": CMU_LICENCE + " (via MIT-licensed repository)", "hdm05": HDM05_LICENCE}


@dataclass
class ClipInfo:
    name: str      # e.g. "cmu-cc/001/001_01"
    source: str    # corpus folder key ("cmu-cc", "cmu-daz/salsa", "hdm05", ...) or "user"
    subject: str   # stable subject id for train/validation splits, e.g. "cmu:1", "hdm05:bd"
    licence: str


def clip_info(path):
    path = Path(path)
    folder, root = corpus_folder(path)
    if folder is None:
        return ClipInfo(name=path.stem, source="user", subject=f"user:{path.stem}", licence="unknown")
    rel = path.resolve().relative_to(root.resolve()).with_suffix("").as_posix()
    stem = path.stem
    if folder == "cmu-cc" or folder == "cmu-deepmimic":
        m = re.match(r"0*(\d+)_", stem)
        subject = f"cmu:{int(m.group(1))}" if m else f"cmu:{stem}"
    elif folder == "cmu-daz/salsa":
        subject = "cmu:60+61"  # couples dancing; SOURCES.md does not say which file is whom
    elif folder == "cmu-daz/indian":
        subject = "cmu:94"
    elif folder == "cmu-expmap":
        # subjects are not identified; the source's own train/test folders keep its split
        subject = f"cmu-expmap:{path.resolve().relative_to(root.resolve()).parts[1]}"
    elif folder == "hdm05":
        m = re.match(r"HDM_([a-z]+)_", stem)
        subject = f"hdm05:{m.group(1)}" if m else f"hdm05:{stem}"
    else:
        subject = f"{folder}:{stem}"
    return ClipInfo(name=rel, source=folder, subject=subject, licence=LICENCES[folder])
