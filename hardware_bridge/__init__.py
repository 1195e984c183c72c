"""Hardware bridge core: DBC-driven CAN codec, calibration, bridge, mock hardware (no rclpy)."""
