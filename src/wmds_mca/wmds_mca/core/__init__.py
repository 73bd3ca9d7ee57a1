"""Pure core of wmds_mca: no rclpy, no python-can, no clock."""
