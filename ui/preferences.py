"""Extension preferences (Edit > Preferences > Add-ons > GAIP Mocap).

Other modules read them with `get_preferences(context)`; it returns None when the extension runs
unregistered (tests that import the package without enabling it), so callers keep their defaults.
"""
import bpy

# The extension's own package: this module is <package>.ui.preferences.
PACKAGE = __package__.rpartition(".")[0]

PROTOCOL_ITEMS = (
    ('gaip', "GAIP line", "One hub with all six sensors on one port, GAIP's text line protocol"),
    ('witmotion', "WitMotion", "WitMotion WT901 family: one sensor per port, 11-byte frames"),
    ('hipnuc', "HiPNUC HI221", "HiPNUC HI221 hub: up to 8 wireless nodes on one port, binary frames with CRC"),
)


class GAIP_AP_preferences(bpy.types.AddonPreferences):
    bl_idname = PACKAGE

    model_file: bpy.props.StringProperty(
        name="Model", subtype='FILE_PATH', default="",
        description="ONNX model used to solve takes and for live preview when the bake or live Model "
                    "field is empty (empty: the model shipped with the extension)")
    protocol: bpy.props.EnumProperty(
        name="Protocol", items=PROTOCOL_ITEMS, default='gaip',
        description="Serial protocol of your sensors, set with Port when Connect finds the Ports field empty")
    port: bpy.props.StringProperty(
        name="Port", default="",
        description="Serial port or URL of the sensors, e.g. /dev/ttyUSB0, COM3 or socket://host:port "
                    "; fills an empty Ports field at Connect (empty: type the ports in the Live capture section)")
    fps: bpy.props.IntProperty(
        name="Frame rate", default=60, min=1, max=240,
        description="Scene frame rate that baked and recorded takes are keyed at (keys keep their times); "
                    "the model itself runs at 60")
    take_folder: bpy.props.StringProperty(
        name="Take folder", subtype='DIR_PATH', default="",
        description="Folder where recorded takes are saved when the scene's Takes folder is empty "
                    "(empty: gaip_takes next to the blend file)")

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.prop(self, "model_file")
        col = layout.column(heading="Sensors")
        col.prop(self, "protocol")
        col.prop(self, "port")
        layout.prop(self, "fps")
        layout.prop(self, "take_folder")


def get_preferences(context=None):
    """The extension's AddonPreferences, or None if it is not enabled as an add-on."""
    context = context or bpy.context
    addon = context.preferences.addons.get(PACKAGE)
    return addon.preferences if addon is not None else None


CLASSES = (GAIP_AP_preferences,)
