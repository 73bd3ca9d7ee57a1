"""Pure core of wmds_motion_control: no rclpy, no python-can, no clock."""
