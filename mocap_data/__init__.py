"""Developer tools for data (not shipped): read mocap files into SMPL motion, retarget them, synthesise
six IMUs, build the training corpus, and score poses. Imports only the runtime (gaip_blender/)."""
