"""The controller: control law, CoP estimator, supervisor, stability analysis, simulator (no rclpy)."""
