"""Thin rclpy adapters over lirl_ros.core."""
