"""What load_imu_file does to every importer's recording before handing it out: the frame rate is
checked, invalid samples (sample_fill.sample_problems) are marked missing, and the records are placed
on the regular frame grid their timestamps give (timing.py). Each step that changes something says so
in `rec.notes`."""
import numpy as np

from ..sample_fill import sample_problems
from .recording import check_fps
from .timing import frame_grid, gap_note, order_note

PER_FRAME = ("acc", "valid", "ori", "quat", "gt_pose", "gt_trans")


def conform(rec, time_field="t"):
    rec.fps = check_fps(rec.fps, rec.path)
    mark_invalid(rec)
    place_on_grid(rec, time_field)
    return rec


def mark_invalid(rec):
    valid = np.asarray(rec.valid, dtype=bool)
    if not valid.all():
        rec.notes.append(f"{int((~valid).sum())} samples marked missing in the file")
    # orientations made from the file's quaternions are rotations unless the quaternion was bad (and a
    # bad calibration is the engine's check): only stored matrices need the matrix test
    problems = sample_problems(rec.acc, rec.ori if rec.quat is None else None, rec.quat)
    bad = np.zeros_like(valid)
    counts = []
    for reason, mask in problems.items():
        hit = mask & valid
        if hit.any():
            counts.append(f"{int(hit.sum())} {reason}")
        bad |= hit
    if counts:
        rec.notes.append(f"{int(bad.sum())} samples invalid ({', '.join(counts)}): treated as missing")
    rec.valid = valid & ~bad


def place_on_grid(rec, time_field):
    rec.missing_frames = np.zeros(len(rec), dtype=bool)
    if rec.timestamps is None:
        return
    grid = frame_grid(rec.timestamps, rec.fps, rec.path, time_field)
    note = order_note(grid)
    if note:
        rec.notes.append(note)
    if grid.regular:
        return
    src, present = grid.sources()
    for name in PER_FRAME:
        arr = getattr(rec, name)
        if arr is not None:
            setattr(rec, name, np.asarray(arr)[src])
    rec.valid &= present[:, None]
    rec.timestamps = grid.times(rec.timestamps, rec.fps)
    rec.missing_frames = ~present
    rec.notes.append(gap_note(grid, rec.timestamps, rec.fps))
