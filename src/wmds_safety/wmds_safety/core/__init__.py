"""Pure core of wmds_safety: no rclpy, no python-can, no clock."""
