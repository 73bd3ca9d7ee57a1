"""Pure core of wmds_common: no rclpy, no python-can, no clock."""
