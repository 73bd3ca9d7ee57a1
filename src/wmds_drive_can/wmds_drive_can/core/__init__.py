"""Pure core of wmds_drive_can: no rclpy, no python-can, no clock."""
