"""Every size the engine accepts from outside, in one place.

These are not tunables (they do not change what the simulation does); they bound what a
preset, a command line or a dashboard client can make the engine read, hold or run.
"""

MAX_PRESET_BYTES = 1_000_000
"""a preset file or upload [bytes]"""
MAX_JSON_DEPTH = 16
"""nesting of a preset's JSON (the tree itself is 4 deep)"""
MAX_JOINTS = 16
"""joints per arm (lists of per-joint values)"""
MAX_IMPACT_POINTS = 8
"""nominal impact points per racket"""
MAX_URDF_BYTES = 20_000_000
"""a robot description [bytes]"""
MAX_MESH_BYTES = 100_000_000
"""one mesh file a robot description names [bytes]"""
MAX_DURATION_S = 86_400.0
"""one headless run, simulated [s]"""
MAX_STEP_TICKS = 100_000
"""ticks one Step command may ask for"""
MAX_PACKAGE_DIRS = 16
"""entries of robot.package_dirs"""
MAX_HELD_JOINTS = 64
"""entries of robot.hold (joints outside the arms held at a set value)"""
MAX_MESH_FILES = 64
"""distinct visual mesh files one world may draw"""
MAX_MESH_SHAPES = 256
"""visual mesh shapes (instances of those files) one world may draw"""
MAX_MESH_FACES = 4_000
"""triangles one visual mesh file is drawn with; a finer mesh is decimated to this"""
