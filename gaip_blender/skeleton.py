"""SMPL topology: joint names, parents, neutral rest offsets, joint sets and the six IMU sites.

Frame (SMPL): +x subject's left, +y up, +z forward. Rest pose is a T-pose. Units: metres.
Numbers from docs/references.md#smpl-skeleton (neutral shape, from MotionGPT hybrik_loc2rot.py / PHC smpl_humanoid.xml).
"""
import numpy as np

JOINT_NAMES = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
    "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hand", "right_hand",
)
NUM_JOINTS = 24

PARENTS = np.array([-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21])

# Offset of each joint from its parent in the rest pose; entry 0 is the pelvis' absolute position.
REST_OFFSETS = np.array([
    [-0.0018, -0.2233, 0.0282], [0.0695, -0.0914, -0.0068], [-0.0677, -0.0905, -0.0043],
    [-0.0025, 0.1090, -0.0267], [0.0343, -0.3752, -0.0045], [-0.0383, -0.3826, -0.0089],
    [0.0055, 0.1352, 0.0011], [-0.0136, -0.3980, -0.0437], [0.0158, -0.3984, -0.0423],
    [0.0015, 0.0529, 0.0254], [0.0264, -0.0558, 0.1193], [-0.0254, -0.0481, 0.1233],
    [-0.0028, 0.2139, -0.0429], [0.0788, 0.1217, -0.0341], [-0.0818, 0.1188, -0.0386],
    [0.0052, 0.0650, 0.0513], [0.0910, 0.0305, -0.0089], [-0.0960, 0.0326, -0.0091],
    [0.2596, -0.0128, -0.0275], [-0.2537, -0.0133, -0.0214], [0.2492, 0.0090, -0.0012],
    [-0.2553, 0.0078, -0.0056], [0.0840, -0.0082, -0.0149], [-0.0846, -0.0061, -0.0103],
])

# TransPose / PIP / DIP joint sets.
LEAF_JOINTS = (7, 8, 12, 20, 21)
REDUCED_JOINTS = (1, 2, 3, 4, 5, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19)
IGNORED_JOINTS = (0, 7, 8, 10, 11, 20, 21, 22, 23)
TRUNK_JOINTS = (0,) + REDUCED_JOINTS  # the paper's 16-joint trunk graph (Fig. 3b)
SIP_JOINTS = (1, 2, 16, 17)

# Six IMUs in TransPose order; orientation = global rotation of these joints.
IMU_NAMES = ("left_forearm", "right_forearm", "left_lower_leg", "right_lower_leg", "head", "pelvis")
IMU_JOINTS = (18, 19, 4, 5, 15, 0)
# The paper's R_l "leaf joints" are the IMU sites other than the root (positions of these joints).
IMU_LEAF_JOINTS = (20, 21, 7, 8, 15)  # wrists, ankles, head: the TransPose leaf targets sans neck

# Left/right mirror permutation of the 24 joints.
MIRROR_PERM = np.array([0, 2, 1, 3, 5, 4, 6, 8, 7, 9, 11, 10, 12, 14, 13, 15, 17, 16, 19, 18, 21, 20, 23, 22])
IMU_MIRROR_PERM = np.array([1, 0, 3, 2, 4, 5])

# Bone naming schemes used by SMPL armatures in the wild (docs/references.md#smpl-bone-names).
_PLAIN = (
    "Pelvis", "L_Hip", "R_Hip", "Spine1", "L_Knee", "R_Knee", "Spine2", "L_Ankle", "R_Ankle",
    "Spine3", "L_Foot", "R_Foot", "Neck", "L_Collar", "R_Collar", "Head", "L_Shoulder",
    "R_Shoulder", "L_Elbow", "R_Elbow", "L_Wrist", "R_Wrist", "L_Hand", "R_Hand",
)
NAMING_SCHEMES = {
    "smpl": _PLAIN,
    "smplx": JOINT_NAMES,
    "fbx": tuple("m_avg_" + n for n in _PLAIN),
}


def rest_joints(offsets=REST_OFFSETS, parents=PARENTS):
    """Absolute rest positions (24,3) from parent offsets."""
    offsets = np.asarray(offsets, dtype=np.float64)
    out = np.zeros_like(offsets)
    for j, p in enumerate(parents):
        out[j] = offsets[j] if p < 0 else out[p] + offsets[j]
    return out


def children(parents=PARENTS):
    kids = [[] for _ in parents]
    for j, p in enumerate(parents):
        if p >= 0:
            kids[p].append(j)
    return kids


def detect_scheme(bone_names):
    """Return the naming scheme whose 24 names are all in bone_names (also accepts f_avg_), or None."""
    names = set(bone_names)
    for key, scheme in NAMING_SCHEMES.items():
        if all(n in names for n in scheme):
            return key
    if all(n.replace("m_avg_", "f_avg_") in names for n in NAMING_SCHEMES["fbx"]):
        return "fbx_female"
    return None


def scheme_names(key):
    if key == "fbx_female":
        return tuple(n.replace("m_avg_", "f_avg_") for n in NAMING_SCHEMES["fbx"])
    return NAMING_SCHEMES[key]
