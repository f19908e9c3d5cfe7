"""The live tick: applies the newest live pose to the target armature (main thread).

`tick(context)` is a plain function: bpy.app.timers calls it through `timer_callback` (timers never
fire under the bpy module, so tests call `tick` directly). It never waits on a device or the engine:
it reads `LiveSession.latest_pose()` (an attribute), applies it if it is new, tells the session when
(for the arrival -> applied latency) and asks to be called again when the next pose can be due:
poses come at the rig's 60 Hz, so the tick sleeps until the sample that releases the next pose is
expected, then polls every 0.5 ms (Blender's event loop adds its own granularity on top).
"""
import bpy

from . import live_runtime

IDLE_INTERVAL = 0.05     # s, no pose yet / nothing to do
POLL_INTERVAL = 0.0005   # s, when the next pose is due
REDRAW_INTERVAL = 0.1    # s, how often the sidebar is redrawn (status rows, countdown)


def next_interval(last_pose, now, period):
    """Seconds until the tick should run again, given the last LivePose.

    The next pose cannot be ready before the sample that releases it arrives, about one period after
    the one that released the last pose (arrivals follow the sensors' clock; when the engine is
    done varies more), so the tick sleeps until then and polls every millisecond after it.
    """
    if last_pose is None:
        return IDLE_INTERVAL
    base = last_pose.t_arrival if last_pose.t_arrival == last_pose.t_arrival else last_pose.t_ready
    due = base + period - now
    if due > POLL_INTERVAL:
        return min(due, IDLE_INTERVAL)
    if due < -2 * period:      # poses stopped coming (no calibration, sensors gone): relax
        return min(IDLE_INTERVAL, 0.25 * period)
    return POLL_INTERVAL


def tick(context=None):
    """One tick. Returns the seconds until the next call, or None when no session runs (stops the timer)."""
    rt = live_runtime.get()
    sess = rt.session
    if sess is None:
        return None
    if sess.recording_failed:
        finish_failed_take(context, sess, rt)
    lp = sess.latest_pose()
    if lp is not None and lp is not rt.last_pose:
        obj = rt.target_object()
        if obj is not None:
            try:
                rt.apply_pose(obj, lp.pose, lp.converted, getattr(lp, "trans", None), translation_mode(context))
            except Exception as exc:   # a renamed bone or a deleted armature must not kill the timer
                rt.message = f"cannot pose {obj.name!r}: {exc}"
                rt.target = ""
            else:
                sess.note_applied(lp, sess.clock())
                rt.applied += 1
        rt.last_pose = lp
    now = sess.clock()
    if now - rt._last_redraw >= REDRAW_INTERVAL:
        rt._last_redraw = now
        st = sess.calibration_status()        # also advances the wizard when no frame comes
        if st["phase"] in ("done", "failed", "cancelled"):
            rt.message = "\n".join([st["instruction"]] + st["problems"]) if st["failed"] else st["instruction"]
        _redraw(context)
    return next_interval(rt.last_pose, sess.clock(), 1.0 / sess.fps)


def translation_mode(context=None):
    """The scene's live Root translation setting as a root_motion.KEY_MODES value ("on" by default)."""
    scene = getattr(context, "scene", None) if context is not None else None
    try:
        return (scene or bpy.context.scene).gaip_live.translation.lower()
    except AttributeError:   # no scene, or the extension's properties are not registered
        return "on"


def finish_failed_take(context, sess, rt):
    """The take writer stopped the take (disk full, read-only folder): list the take as Stop would
    (its file holds every frame before the failure), keep the message for the panel, report it."""
    from .live_takes import finish_recording
    rec = sess.take_failed_recording()
    if rec is None:
        return
    msg = rec.error or f"recording of {rec.path} stopped"
    try:
        finish_recording(context if getattr(context, "scene", None) is not None else bpy.context, rec)
    except Exception as exc:   # keying must not kill the timer; the file is kept either way
        msg = f"{msg}; the take is kept in {rec.path}, but keying failed: {exc}"
    rt.take_error = msg
    try:
        bpy.ops.gaip.live_report(message=msg)
    except Exception as exc:   # an ERROR report raises RuntimeError carrying it: that one is done
        if msg not in str(exc):  # no usable context: the panel and the console still say it
            print(f"[GAIP] ERROR: {msg}")


def _redraw(context):
    screen = getattr(context, "screen", None) if context is not None else None
    if screen is None:
        wm = bpy.context.window_manager if bpy.context else None
        screens = [w.screen for w in wm.windows] if wm is not None else []
    else:
        screens = [screen]
    for scr in screens:
        for area in scr.areas:
            if area.type == 'VIEW_3D':
                area.tag_redraw()


def timer_callback():
    """What bpy.app.timers calls: tick with the current context."""
    return tick(bpy.context)


def start_timer():
    if not bpy.app.timers.is_registered(timer_callback):
        bpy.app.timers.register(timer_callback, first_interval=IDLE_INTERVAL, persistent=True)


def stop_timer():
    if bpy.app.timers.is_registered(timer_callback):
        bpy.app.timers.unregister(timer_callback)

