"""Reading the extension's preferences (the AddonPreferences class itself is registered by ui/)."""
import bpy

# The extension's own package: this module is <package>.blender.preferences.
PACKAGE = __package__.rpartition(".")[0]


def get_preferences(context=None):
    """The extension's AddonPreferences, or None if it is not enabled as an add-on (tests that import
    the package without enabling it), so callers keep their defaults."""
    context = context or bpy.context
    addon = context.preferences.addons.get(PACKAGE)
    return addon.preferences if addon is not None else None
