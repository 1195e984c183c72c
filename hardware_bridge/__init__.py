"""Hardware bridge core: CAN codec (DBC-driven), calibration, bridge and mock hardware (no rclpy)."""
