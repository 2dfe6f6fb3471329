"""Control: paths on the map, limited trajectories, and the setpoint limiter.

``paths`` (search + shortcut + replanning, imports scikit-image) is imported on its own:
``from fp_flight.control.paths import plan_path``.
"""

from fp_flight.control.limiter import Geofence, LimitedSetpoint, SetpointLimiter
from fp_flight.control.setpoint import Setpoint
from fp_flight.control.trajectory import Trajectory, TrajectoryLimits

__all__ = ["Geofence", "LimitedSetpoint", "Setpoint", "SetpointLimiter", "Trajectory",
           "TrajectoryLimits"]
