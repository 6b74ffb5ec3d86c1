"""lirl_ros: inverse reinforcement learning with leveraged Gaussian processes, on ROS 2."""

__version__ = "0.1.0"
