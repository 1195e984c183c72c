"""Balance core: robot model, control law, CoP estimation, analysis, simulation (no rclpy)."""
