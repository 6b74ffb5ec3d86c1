"""MCAP (rosbag2 layout) recording, reading, repair and replay."""
