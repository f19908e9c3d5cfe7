"""Developer tools (not shipped): the `python -m gaip_blender ...` command line and what only it runs
(evaluation, benchmarks, fuzzing, soak, simulators on pseudo-terminals, device latency)."""
