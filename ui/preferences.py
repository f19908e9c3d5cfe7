"""Extension preferences (Edit > Preferences > Add-ons > GAIP Mocap); read them with
blender.preferences.get_preferences."""
import bpy

from ..blender.preferences import PACKAGE
from ..gaip_blender.devices import protocols


class GAIP_AP_preferences(bpy.types.AddonPreferences):
    bl_idname = PACKAGE

    model_file: bpy.props.StringProperty(
        name="Model", subtype='FILE_PATH', default="",
        description="ONNX model used to solve takes and for live preview when the bake or live Model "
                    "field is empty (empty: the model shipped with the extension)")
    protocol: bpy.props.EnumProperty(
        name="Protocol", items=protocols.enum_items(), default=protocols.get(protocols.GAIP).enum_key,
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


CLASSES = (GAIP_AP_preferences,)
