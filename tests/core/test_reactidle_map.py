"""The built-in skeleton map of ReActIdle (github.com/Enekoassets/ReActIdle, MIT; the clips are not in
the repository): it is picked by the rig's joint names, its rest pose is the rig's hierarchy with the
upper arms rolled back, and the corpus gives its clips a performer subject and the MIT licence."""
import shutil

import numpy as np

from gaip_mocap.gaip_blender.rotations import axis_angle_to_matrix, geodesic_angle
from gaip_mocap.mocap_data.corpus import describe, split_of
from gaip_mocap.mocap_data.motion import load_map, load_smpl_motion, read_source
from gaip_mocap.mocap_data.motion.detect import detect_map
from gaip_mocap.mocap_data.motion.maps import MAP_DIR

BIND = MAP_DIR / "reactidle_bind.bvh"


def test_map_is_detected_and_its_rest_file_is_the_rolled_rig(tmp_path):
    smap = load_map("reactidle")
    assert smap.rest_file is not None and smap.rest_file.resolve() == BIND.resolve()
    src = read_source(BIND)
    assert detect_map(src.names, BIND, src.parents).name == "reactidle"
    for side in ("L", "R"):      # the bind frame turns each upper arm -45 deg about its length (x)
        j = src.names.index(f"upper_arm.{side}")
        roll = axis_angle_to_matrix(np.array([np.radians(-45.0), 0.0, 0.0]))
        assert np.degrees(geodesic_angle(src.local_rots[0, j], roll)) < 1e-3
    others = [j for j, n in enumerate(src.names) if not n.startswith("upper_arm")]
    assert np.degrees(geodesic_angle(src.local_rots[0, others], np.eye(3))).max() < 1e-6


def test_a_clip_of_the_rig_retargets_with_the_map(tmp_path):
    clip = tmp_path / "001_acted.bvh"
    shutil.copyfile(BIND, clip)
    motion = load_smpl_motion(clip)
    assert motion.skeleton_map == "reactidle" and motion.reference == "file"
    assert np.isfinite(motion.local_rots).all() and motion.local_rots.shape[1:] == (24, 3, 3)


def test_corpus_names_the_performer_and_the_licence():
    source, subject, licence = describe("reactidle/genuine/007_genuine.bvh")
    assert (source, subject) == ("reactidle", "reactidle:7") and licence.startswith("MIT")
    assert describe("reactidle/acted/007_acted.bvh")[1] == subject        # the same person
    assert split_of(source, subject) == "train"
