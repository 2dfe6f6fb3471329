"""fp-flight: multi-drone frontier exploration with Frontier Prioritization (FP).

Rooms (see docs/architecture.md): ``vehicle`` (MAVLink link), ``perception`` (KISS-ICP odometry,
voxel map, frontiers), ``fp`` (the paper's viewpoint processor), ``planners``,
``control``, ``comms``, ``logging``, ``review``; ``agent`` joins them on the drone.
"""

__version__ = "0.1.0"
