"""What a corpus clip shows, for per-activity figures: activity_of(file) -> one of ACTIVITIES.

From the clip's path relative to the corpus root (manifest "file"): cmu-expmap and HDM05 by their
action / class folder, cmu-daz by its folder (salsa, Indian dance), cmu-cc by the CMU trial
descriptions (cmu-trials.csv of the corpus; the table below holds the trials the corpus has).
LOCOMOTION: the activities the translation targets are stated for (walking, running).
"""
from pathlib import PurePosixPath

ACTIVITIES = ("walking", "running", "jumping", "dance", "martial arts", "sports", "playground", "everyday")
LOCOMOTION = ("walking", "running")

# HDM05 classes of the corpus (hdm05/<class>/): 1 deposit floor, 2 elbow-to-knee, 3 grab high, 4 hop,
# 5 jog in a circle, 6 kick, 7 lie down, 8 rotate arms, 9 sneak, 10 squat, 11 throw.
HDM05 = {"1": "everyday", "2": "everyday", "3": "everyday", "4": "jumping", "5": "running",
         "6": "martial arts", "7": "everyday", "8": "everyday", "9": "walking", "10": "everyday",
         "11": "sports"}
EXPMAP = {"walking": "walking", "walking_extra": "walking", "running": "running", "jumping": "jumping",
          "basketball": "sports", "basketball_signal": "sports", "soccer": "sports",
          "directing_traffic": "everyday", "washwindow": "everyday"}
# CMU trials (subject, trial) -> activity, from their descriptions in cmu-trials.csv.
CMU_TRIALS = {
    (1, 1): "jumping", (1, 8): "playground", (1, 14): "playground",
    (2, 1): "walking", (2, 2): "walking", (2, 3): "running", (2, 4): "jumping", (2, 5): "martial arts",
    (2, 6): "everyday", (2, 7): "martial arts", (2, 8): "martial arts", (2, 9): "martial arts",
    (2, 10): "everyday", (3, 1): "walking", (3, 2): "walking", (3, 3): "walking", (3, 4): "walking",
    (6, 1): "walking", (7, 4): "walking", (7, 5): "walking", (7, 12): "walking",
}


def activity_of(file):
    parts = PurePosixPath(str(file).replace("\\", "/")).parts
    if len(parts) < 2:
        return "everyday"
    source = parts[0]
    if source == "hdm05":
        return HDM05.get(parts[1], "everyday")
    if source == "cmu-expmap" and len(parts) >= 3:
        return EXPMAP.get(parts[2], "everyday")
    if source == "cmu-daz":
        return "dance"
    if source == "cmu-cc" and len(parts) >= 3 and parts[1].isdigit():
        subject = int(parts[1])
        stem = PurePosixPath(parts[-1]).stem
        trial = int(stem.split("_")[-1]) if stem.split("_")[-1].isdigit() else -1
        if (subject, trial) in CMU_TRIALS:
            return CMU_TRIALS[(subject, trial)]
        return {6: "sports", 7: "walking"}.get(subject, "everyday")
    return "everyday"
