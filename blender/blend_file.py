"""Reading and writing a .blend that other bakes may write too, without losing anyone's takes.

Every writer (the bake command, the batch-bake operator) takes the file's lock (gaip_blender.file_lock),
re-reads the file under it, adds what other writers put there since this session read it (their Actions
and objects, appended), and writes atomically (a temporary file, then a rename). Readers open the file
under the same lock, so nobody reads a file half written.

    synced = open_blend(path)                   # or Synced.of(path) for a file already open
    ... bake ...
    report = save_merged(path, synced)          # WriteReport(path, appended, fallback=None)
"""
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import bpy

from ..gaip_blender.errors import GaipError, InputError
from ..gaip_blender.file_lock import LockTimeout, file_lock, file_stamp

KINDS = ("actions", "objects")
LOCK_TIMEOUT_S = 120.0


@dataclass
class Synced:
    """What this session last read from (or wrote to) the file: its stamp and the data-block names in it."""
    stamp: object = None
    names: dict = field(default_factory=lambda: {k: set() for k in KINDS})


@dataclass
class WriteReport:
    path: Path
    appended: dict  # kind -> names added from other writers' saves
    fallback: Path = None


def check_writable(path):
    """InputError naming the file when it (or its folder) cannot be written: said before any work is done."""
    path = Path(path)
    folder = path.parent
    if folder.exists() and not folder.is_dir():
        raise InputError("is not a folder: the .blend cannot go there", path=folder)
    if not folder.exists():
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"cannot create the folder ({exc.strerror or exc})", path=folder) from None
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError("the folder is not writable: the .blend and its lock file go there", path=folder)
    if path.exists() and not os.access(path, os.W_OK):
        raise InputError("the .blend is read-only", path=path)


def names_in(path):
    """{kind: set of names} of the actions and objects stored in a .blend (read, nothing appended)."""
    with bpy.data.libraries.load(str(path)) as (src, _dst):
        return {k: set(getattr(src, k)) for k in KINDS}


def _copy_for_reading(path, folder):
    """Blender refuses to load from the file it has open: read a copy instead (taken under the lock)."""
    copy = Path(folder) / f"read-{os.getpid()}.blend"
    shutil.copyfile(path, copy)
    return copy


def _readable_error(path, exc):
    reason = str(exc).removeprefix("Error: ").strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return InputError(f"cannot read it as a .blend ({reason}); the file is left unchanged", path=path)


def open_blend(path, timeout=LOCK_TIMEOUT_S):
    """Open an existing .blend (or start an empty file if there is none) under its lock. Returns Synced."""
    path = Path(path).resolve()
    with file_lock(path, timeout):
        if not path.is_file():
            bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
            return Synced()
        try:
            bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
        except RuntimeError as exc:  # a truncated or foreign file: bpy says "Error: ... Missing DNA block"
            raise _readable_error(path, exc) from None
        return _current_state(path)


# What this Blender session last read from or wrote to its own file (set by the load/save handlers the
# extension registers), so that a save after other bakes wrote the file keeps their takes.
_SESSION = {}


def _session_names():
    return {k: {b.name for b in getattr(bpy.data, k)} for k in KINDS}


def _current_state(path):
    return Synced(file_stamp(path), _session_names())


@bpy.app.handlers.persistent
def remember_session_file(*_args):
    """load_post / save_post handler: the open file as this session now knows it."""
    path = bpy.data.filepath
    if path:
        _SESSION[str(Path(path).resolve())] = _current_state(path)


def session_synced(path):
    """Synced of the session's open file: from the handlers, else (never synced, e.g. a file opened
    before the extension was enabled) the file as it is now."""
    path = Path(path).resolve()
    known = _SESSION.get(str(path))
    if known is not None:
        return known
    return _current_state(path) if path.is_file() else Synced()


def _new_on_disk(path, since, tmp):
    """(copy of the file, {kind: names on disk that were not there when this session last synced})."""
    copy = _copy_for_reading(path, tmp)
    try:
        on_disk = names_in(copy)
    except (OSError, RuntimeError) as exc:
        raise _readable_error(path, exc) from None
    return copy, {k: sorted(on_disk[k] - since.names.get(k, set())) for k in KINDS}


def _append(source, names, scene):
    """Append the named actions and objects of the .blend `source`; objects go into the scene if they are
    in no collection. Returns {kind: names as they are now} (Blender may have renamed them)."""
    with bpy.data.libraries.load(str(source), link=False) as (_src, dst):
        for k in KINDS:
            setattr(dst, k, list(names.get(k, ())))
    got = {k: [b.name for b in getattr(dst, k) if b is not None] for k in KINDS}
    for obj in (o for o in dst.objects if o is not None):
        if not obj.users_collection:
            scene.collection.objects.link(obj)
    for lib in [lib for lib in bpy.data.libraries if Path(bpy.path.abspath(lib.filepath)).name == Path(source).name]:
        bpy.data.libraries.remove(lib)
    return got


def _make_room(names):
    """Rename this session's own blocks whose names the file's new blocks use, so that what others saved
    keeps its name in the file (other writers find their data by the names they left)."""
    for k in KINDS:
        coll = getattr(bpy.data, k)
        for name in names[k]:
            block = coll.get(name)
            if block is not None:
                n = 1
                while f"{name}.{n:03d}" in coll or f"{name}.{n:03d}" in names[k]:
                    n += 1
                block.name = f"{name}.{n:03d}"


def _merge_into_session(path, since, scene):
    """Session path (the batch-bake operator): append into this session what others saved since `since`."""
    with tempfile.TemporaryDirectory(prefix="gaip-merge-") as tmp:
        copy, new = _new_on_disk(path, since, tmp)
        if not any(new.values()):
            return {k: [] for k in KINDS}
        _make_room(new)
        return _append(copy, new, scene)


def _reopen_and_add_own(path, since, own):
    """Command path: open the file as it is now and append this run's own blocks to it (written to a
    temporary .blend first). Nothing already in the file is renamed or replaced."""
    with tempfile.TemporaryDirectory(prefix="gaip-merge-") as tmp:
        mine = Path(tmp) / "mine.blend"
        blocks = {b for k in KINDS for name in own.get(k, ()) if (b := getattr(bpy.data, k).get(name)) is not None}
        bpy.data.libraries.write(str(mine), blocks, compress=False)
        try:
            bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
        except RuntimeError as exc:
            raise _readable_error(path, exc) from None
        kept = {k: sorted(names - since.names.get(k, set())) for k, names in _session_names().items()}
        _append(mine, own, bpy.context.scene)
        return kept


def _save_copy(filepath):
    bpy.ops.wm.save_as_mainfile(filepath=str(filepath), compress=True, copy=True)


def _write_atomically(path):
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}.blend")
    try:
        _save_copy(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _fallback_path(path):
    stamp = time.strftime("%Y%m%d-%H%M%S")
    name = f"{path.stem}.unsaved-{stamp}-{os.getpid()}.blend"
    for folder in (path.parent, Path(tempfile.gettempdir())):
        if os.access(folder, os.W_OK):
            return folder / name
    return Path(tempfile.gettempdir()) / name


def save_merged(path, since, scene=None, timeout=LOCK_TIMEOUT_S, own=None):
    """Write this session's data to `path`, keeping what other writers saved there since `since`.

    Under the lock, when the file changed since `since`:
    - own given ({kind: names} this run created: the bake command): the file is opened as it is now and
      only those blocks are appended to it, so the session afterwards holds the file's data (callers
      must look their objects up again by the names in WriteReport.own);
    - own None (an interactive session, which must keep its unsaved work): what others saved is appended
      into the session.
    Then the file is written atomically. Returns WriteReport (appended: what others had saved) and
    updates `since`. If the lock cannot be had within `timeout`, the session is saved to a side file
    beside it (or in the temp folder) and a GaipError names it.
    """
    path = Path(path).resolve()
    scene = scene or bpy.context.scene
    try:
        with file_lock(path, timeout):
            appended = {k: [] for k in KINDS}
            if path.is_file() and file_stamp(path) != since.stamp:
                if own is not None:
                    appended = _reopen_and_add_own(path, since, own)
                else:
                    appended = _merge_into_session(path, since, scene)
            _write_atomically(path)
            now = _current_state(path)
            since.stamp, since.names = now.stamp, now.names
            if bpy.data.filepath and Path(bpy.data.filepath).resolve() == path:
                _SESSION[str(path)] = now
            return WriteReport(path, appended)
    except LockTimeout as exc:
        fallback = _fallback_path(path)
        _save_copy(fallback)
        raise GaipError(f"{exc}; nothing was written to it: the baked takes are saved in {fallback}") from None
