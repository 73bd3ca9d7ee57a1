"""Pure core of wmds_sim: no rclpy, no python-can, no clock."""
