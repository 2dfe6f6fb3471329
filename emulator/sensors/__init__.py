"""Emulated sensors (ray cast into a world's Open3D scene) and the scan wire format.

    from emulator.sensors import Lidar, LidarConfig
    lidar = Lidar(LidarConfig(), world.scene)
    points, times = lidar.scan(world_from_sensor_start, world_from_sensor_end)
"""

from emulator.sensors.lidar import HEIGHT_OBSERVABLE_FOV_V, Lidar, LidarConfig
from emulator.sensors.poses import pose_matrix

__all__ = ["HEIGHT_OBSERVABLE_FOV_V", "Lidar", "LidarConfig", "pose_matrix"]
