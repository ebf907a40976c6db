"""The juggler's engine: world, vision, observer, planner, controller, runner, parameters.

Never imports viser; the dashboard (``webapp``) only reads snapshots and writes parameters.
Import the modules you need (``engine.params``, ``engine.presets``, ``engine.runner``, ...):
this package imports nothing itself, so reading a preset does not load DART or numba.
"""
