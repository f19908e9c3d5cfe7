"""The true frame rate of a clip: some headers lie (SOURCES.md of the corpus).

Order: a per-folder override from SOURCES.md, then cmu-trials.csv (for clips whose subject and trial
are known and which are raw CMU captures, not re-timed conversions), then the header.
"""
import csv
import functools
from pathlib import Path

# folder -> fps, from ../shared/data/mocap/SOURCES.md ("true frame rate" column)
FOLDER_FPS = {
    "cmu-cc": 60.0,          # the header's Frame Time is right; the converter re-timed to 60
    "cmu-daz/salsa": 60.0,   # header wrongly says 120
    "cmu-daz/indian": 120.0,
    "cmu-expmap": 120.0,     # inferred by the source; undocumented
    "cmu-deepmimic": 30.0,
    "hdm05": 120.0,          # file suffix _120
}
# cmu-daz folders hold CMU subjects (SOURCES.md): used to look the rate up in cmu-trials.csv
FOLDER_SUBJECTS = {"cmu-daz/salsa": (60, 61), "cmu-daz/indian": (94,)}


@functools.lru_cache(maxsize=8)
def load_trials(csv_path):
    """{(subject, trial): fps} from cmu-trials.csv."""
    out = {}
    try:
        with open(csv_path, newline="", encoding="utf-8", errors="replace") as fh:
            for row in csv.DictReader(fh):
                try:
                    out[(int(row["Subject"]), int(row["Trial #"]))] = float(row["framerate"])
                except (KeyError, TypeError, ValueError):
                    continue
    except OSError:
        pass
    return out


def corpus_folder(path):
    """('cmu-daz/salsa', corpus root) for a file inside the corpus, else (None, None)."""
    parts = Path(path).resolve().parts
    for i, part in enumerate(parts):
        for key in sorted(FOLDER_FPS, key=len, reverse=True):
            kp = tuple(key.split("/"))
            if parts[i:i + len(kp)] == kp:
                return key, Path(*parts[:i])
    return None, None


def true_fps(path, header_fps):
    folder, root = corpus_folder(path)
    if folder is not None:
        subjects = FOLDER_SUBJECTS.get(folder)
        if subjects:
            trials = load_trials(str(root / "cmu-trials.csv"))
            rates = {fps for (s, _), fps in trials.items() if s in subjects}
            if len(rates) == 1:
                return rates.pop()
        return FOLDER_FPS[folder]
    # a raw CMU trial named like 60_01.bvh outside the corpus: trust the header (no table to check)
    return float(header_fps)
