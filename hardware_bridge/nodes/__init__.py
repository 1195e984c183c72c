"""rclpy adapters of the hardware bridge and the mock hardware (imported only with ROS 2).

Also the ROS-free pieces they host: `rig` (bridge + mock on shared buses) and `bridge_cycle`
(the standalone bridge's cycle, run in a process without rclpy).
"""
