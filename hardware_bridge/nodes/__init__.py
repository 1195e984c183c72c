"""rclpy adapters of the hardware bridge and the mock hardware (imported only with ROS 2)."""
