"""rclpy adapters of the CoP estimator and the balance supervisor, and their shared helpers."""
