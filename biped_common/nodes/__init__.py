"""The rclpy plumbing both packages' nodes share, one module per concern."""
