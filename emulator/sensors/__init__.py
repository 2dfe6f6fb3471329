"""Emulated sensors (ray cast into a world's Open3D scene) and the scan wire format.

    from emulator.sensors import Lidar, LidarConfig
    lidar = Lidar(LidarConfig(), world.scene)
    points, times = lidar.scan(world_from_sensor_start, world_from_sensor_end)
"""

from emulator.sensors.depth import DepthCamera, DepthConfig
from emulator.sensors.lidar import HEIGHT_OBSERVABLE_FOV_V, Lidar, LidarConfig
from emulator.sensors.poses import pose_matrix
from emulator.sensors.stream import SCAN_PORT_BASE, ScanSender, encode_scan, scan_port

__all__ = [
    "HEIGHT_OBSERVABLE_FOV_V", "SCAN_PORT_BASE", "DepthCamera", "DepthConfig", "Lidar",
    "LidarConfig", "ScanSender", "encode_scan", "pose_matrix", "scan_port",
]
