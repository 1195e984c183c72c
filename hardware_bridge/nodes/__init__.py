"""rclpy adapters of the hardware bridge and the mock hardware (imported only with ROS 2).

Also `rig`, ROS-free: bridge + mock on shared buses, as the nodes and the cycles host them.
"""
