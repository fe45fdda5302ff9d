# The full report (about 4 minutes on 2 idle cores, 246 s on 06e6560): `flipbench report full` (or no NAME).
# Its sections are the full profile (profile.yaml beside this file):
# threshold modes with 6 repeats, stage breakdown, the accuracy-vs-cost sweep
# (sweeps/accuracy_vs_cost.yaml), renders.
schema: 1
name: full
title: "flipbench report: what accuracy costs in time"
profile: full
