"""The lab's tools: tune gains, replay bags offline, the Foxglove layout (no ROS)."""
