"""Blender helpers (bpy, nothing registered): armatures, keyframing, baking, take export, the live
runtime. The shipped runtime below (gaip_blender/) never imports bpy; operators/ and ui/ above hold
only registered classes and call into these modules."""
