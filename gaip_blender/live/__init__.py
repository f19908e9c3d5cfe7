"""Live capture without bpy: a LiveSession (rig + calibration wizard + online engine + take recording).

- `session`  LiveSession, LivePose, Recording (threads and what runs where: see its docstring)
- `wizard`   the two-step calibration as a clock-driven state machine the UI polls
- `bench`    arrival -> pose-applied latency and CPU share (`python -m gaip_blender live-bench`)
"""
