"""The composed ROS 2 node suite: bridge, estimator, balance (and mock) in one process."""
