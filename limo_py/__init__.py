"""
limo_py: LIMO lidar-monocular visual odometry in Python (GA-LIMO's odometry), KITTI I/O and metrics, and
synthetic KITTI-layout sequences. See docs/limo.md.
"""
