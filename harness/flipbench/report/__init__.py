"""`flipbench report`: the threshold report, accuracy vs cost, stage breakdown, renders.

Modules: document (Markdown + HTML + CSV writer), runs (in-memory timed runs,
the sweep's point function), threshold, pareto, stages, plots, metadata,
profiles (quick / full settings) and build (puts it all together).
"""
