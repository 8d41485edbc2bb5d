"""Bring robot recordings (ROS 1 / ROS 2 bags, Intel RealSense files, TUM RGB-D folders) and phone
LiDAR recordings (Stray Scanner, ScanNet++ iPhone, Record3D; their shared stages in ``lidar``) into
the dataset layout, and corrected depth back out as a bag; ``rosbags`` and ``rosbags-image`` (extra
``bags``) are imported only where a bag is read or written, ``lz4`` / ``lzfse`` (extra ``phones``)
only where ScanNet++ LZ4 or Record3D LZFSE depth is read."""

__all__ = [
    "bagexport",
    "bagreader",
    "layout",
    "lidar",
    "pairing",
    "realsense",
    "record3d",
    "register",
    "rosbag",
    "rosmsg",
    "scannetpp",
    "stray",
    "transforms",
    "tum",
    "undistort",
    "units",
]
