"""Pure core of wmds_bringup: no rclpy, no python-can, no clock."""
