# cop_estimator node parameters (ROS 2 parameter YAML). Units SI; frames: base_footprint
# (x forward, y left), left_sole / right_sole (origin at the sole centre).
# Keyed `/**/<node>:` (the node in any namespace): rcl applies a plain `<node>:` key to
# the node `/<node>` only, so under `-r __ns:=/robot1` or a launch namespace it would be
# silently ignored.
/**/cop_estimator:
  ros__parameters:
    left_sole_in_base_m: [0.0, 0.075]     # m
    right_sole_in_base_m: [0.0, -0.075]   # m
    min_foot_force_n: 2.0                 # N: a foot is in contact from this Fz
    min_total_force_n: 5.0                # N: the whole CoP is trusted from this total
    edge_warning_m: 0.005                 # m: at_edge when the margin is at most this
