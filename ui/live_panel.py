"""The "Live capture" and "Takes" sections of the GAIP sidebar tab.

Drawing only reads: the session's status() and calibration_status() (cheap, no device access); the
live tick redraws the sidebar ~10 times a second while connected. `sensor_rows` and
`calibration_lines` are plain functions of those dicts (tested without drawing).
"""
import bpy

from ..blender import live_runtime

STATE_ICONS = {"ok": 'CHECKMARK', "stale": 'TIME', "lost": 'ERROR', "waiting": 'QUESTION'}


def sensor_rows(status):
    """[(label, text, icon)] per sensor: state, rate Hz, age of the last sample, drop %, calibration."""
    rows = []
    for s in status["sensors"]:
        if s["state"] == "ok":
            age = f"{1000 * s['age_s']:.0f} ms"
        elif s["age_s"] == float("inf"):
            age = "no data"
        else:
            age = f"{s['age_s']:.1f} s ago"
        cal = "calibrated" if s.get("calibrated") else "not calibrated"
        if s.get("reconnected_since_calibration"):
            cal = "reconnected: recalibrate"
        text = (f"{'connected' if s['connected'] else s['state']}, {s['rate_hz']:.0f} Hz, {age}, "
                f"{s['drop_pct']:.0f} % drop, {cal}")
        rows.append((s["label"], text, STATE_ICONS.get(s["state"], 'QUESTION')))
    return rows


def calibration_lines(cal_status):
    """[(text, icon)]: validity, the wizard's instruction and countdown, problems."""
    if cal_status["phase"] in ("countdown_hold", "hold", "countdown_tpose", "tpose"):
        lines = [(f"{cal_status['instruction']}", 'INFO'),
                 (f"{cal_status['remaining_s']:.1f} s (total {cal_status['total_remaining_s']:.1f} s)", 'TIME')]
    elif cal_status["failed"]:
        lines = [("Calibration rejected:", 'ERROR')] + [(p, 'DOT') for p in cal_status["problems"]]
    else:
        lines = [("Calibration valid" if cal_status["valid"] else "Not calibrated",
                  'CHECKMARK' if cal_status["valid"] else 'ERROR')]
    if cal_status["failed"] and cal_status["valid"]:
        lines.append(("The previous calibration stays in force", 'INFO'))
    return lines


def _multiline(layout, text, icon='NONE', width=60):
    words, line, first = text.split(), "", True
    for w in words:
        if line and len(line) + len(w) + 1 > width:
            layout.label(text=line, icon=icon if first else 'BLANK1')
            line, first = w, False
        else:
            line = f"{line} {w}".strip()
    if line:
        layout.label(text=line, icon=icon if first else 'BLANK1')


class GAIP_PT_live(bpy.types.Panel):
    bl_idname = "GAIP_PT_live"
    bl_label = "Live capture"
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "GAIP"
    bl_parent_id = "GAIP_PT_main"

    def draw(self, context):
        layout = self.layout
        s = context.scene.gaip_live
        rt = live_runtime.get()
        sess = rt.session
        col = layout.column(align=True)
        col.enabled = sess is None
        col.prop(s, "protocol", text="")
        col.prop(s, "ports")
        col.prop(s, "model_path")
        layout.prop(s, "target")
        layout.prop(s, "smoothing")
        layout.prop(s, "anchoring")
        layout.prop(s, "mirror", text="Mirror mean (re-solve)")
        row = layout.row(align=True)
        row.prop(s, "translation", text="Root")
        if s.translation == 'ON':
            row.prop(s, "floor", text="", icon='VIEW_PERSPECTIVE', toggle=True)
            row.prop(s, "foot_lock", text="", icon='LOCKED', toggle=True)
        row = layout.row(align=True)
        if sess is None:
            row.operator("gaip.live_connect", icon='PLUGIN')
            row.operator("gaip.live_simulator", icon='FILE_MOVIE')
            layout.prop(s, "sim_take")
            return
        row.operator("gaip.live_disconnect", icon='CANCEL')
        st = sess.status()
        box = layout.box()
        for label, text, icon in sensor_rows(st):
            r = box.row()
            r.label(text=label, icon=icon)
            r.label(text=text)
        eng = st["engine"]
        if not eng["running"]:
            box.label(text="No model: live preview off", icon='ERROR')
        elif eng["errors"]:
            box.label(text=f"Engine errors: {eng['errors']} ({eng['last_error']})", icon='ERROR')
        elif s.translation == 'ON' and sess.engine is not None and sess.engine.translation is None:
            box.label(text="No translation model: the root stays in place", icon='INFO')
        cal = sess.calibration_status()
        box = layout.box()
        for text, icon in calibration_lines(cal):
            _multiline(box, text, icon)
        if cal["phase"] in ("countdown_hold", "hold", "countdown_tpose", "tpose"):
            box.operator("gaip.live_calibrate_cancel", icon='X')
        else:
            box.operator("gaip.live_calibrate", icon='ORIENTATION_GIMBAL')
            sub = box.column(align=True)
            sub.prop(s, "hold_alignment")
            sub.prop(s, "countdown_s")
            sub.prop(s, "hold_s")
            sub.prop(s, "transition_s")
            sub.prop(s, "tpose_s")
        rec = st["recording"]
        if rec is None:
            row = layout.row(align=True)
            row.prop(s, "take_name", text="")
            row.operator("gaip.live_record", icon='REC')
            if rt.take_error:
                _multiline(layout, rt.take_error, 'ERROR')
        else:
            layout.label(text=f"Recording {rec['name']}: {rec['seconds']:.1f} s", icon='REC')
            if rec["error"]:
                _multiline(layout, rec["error"], 'ERROR')
            layout.operator("gaip.live_stop", icon='PAUSE')
        if rt.message:
            _multiline(layout, rt.message, 'INFO')


class GAIP_UL_takes(bpy.types.UIList):
    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        row = layout.row()
        row.label(text=item.name, icon='ACTION' if item.action else 'FILE')
        row.label(text=f"{item.frames} fr {item.mode}".strip())


class GAIP_PT_takes(bpy.types.Panel):
    bl_idname = "GAIP_PT_takes"
    bl_label = "Takes"
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "GAIP"
    bl_parent_id = "GAIP_PT_main"

    def draw(self, context):
        layout = self.layout
        s = context.scene.gaip_live
        layout.template_list("GAIP_UL_takes", "", s, "takes", s, "takes_index", rows=4)
        col = layout.column(align=True)
        col.enabled = 0 <= s.takes_index < len(s.takes)
        row = col.row(align=True)
        row.operator("gaip.take_rename", text="Rename", icon='GREASEPENCIL')
        row.operator("gaip.take_delete", text="Delete", icon='TRASH')
        row = col.row(align=True)
        row.operator("gaip.take_rebake", text="Re-bake", icon='FILE_REFRESH').mode = 'ONLINE'
        row.operator("gaip.take_resolve_offline", icon='MOD_TIME')
        row = col.row(align=True)
        row.operator("gaip.take_export", text="Export BVH", icon='EXPORT').format = 'BVH'
        row.operator("gaip.take_export", text="Export FBX", icon='EXPORT').format = 'FBX'
        layout.prop(s, "takes_dir")
        layout.operator("gaip.takes_refresh", icon='VIEWZOOM')


CLASSES = (GAIP_PT_live, GAIP_UL_takes, GAIP_PT_takes)
