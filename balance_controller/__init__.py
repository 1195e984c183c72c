"""The controller: control law, CoP estimator, supervisor, analysis, simulator (no rclpy)."""
