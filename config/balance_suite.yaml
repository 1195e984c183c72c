# balance_suite (composed mode) parameters, ROS 2 parameter YAML. One process hosts the
# nodes balance_suite, hardware_bridge, cop_estimator, balance (and mock_hardware):
#   ros2 run biped_balance balance_suite --ros-args --params-file config/balance_suite.yaml \
#       --params-file config/balance.yaml
# Details: docs/ros.md.
# Keyed `/**/<node>:` (the node in any namespace): rcl applies a plain `<node>:` key to
# the node `/<node>` only, so under `-r __ns:=/robot1` or a launch namespace it would be
# silently ignored.
/**/balance_suite:
  ros__parameters:
    mock: false                   # true: the mock robot on a private virtual bus (simulation)
    scenario: pilot-slope         # with mock: a lockstep scenario (gc-vs-nogc, frontal-slope, push, ...)
    publish_rate_hz: 1000.0       # every 1 kHz topic (cycles decimated below 1000)
    record_dir: ''                # '' = no bag; else an MCAP bag is written there
    executor: events              # events (EventsExecutor) | single (SingleThreadedExecutor)
    realtime_priority: 10         # SCHED_FIFO of the cycle thread (0 = none); measured better here (docs/ros.md)
    cpu_latency_us: 0             # PM QoS CPU wake-up latency held while running (-1 = not asked; needs write access to /dev/cpu_dma_latency); measured better here (docs/ros.md)
    busy_wait_us: 0.0             # > 0: the cycle thread polls the clock that long before each deadline instead of sleeping; 60 measured here: period-error p99 ~4x lower but more lost cycles (docs/ros.md)
    lock_memory: true             # mlockall the cycle process before its cycle starts (needs root, CAP_IPC_LOCK or memlock unlimited; granted or refused is logged)
    gil_switch_interval_us: 5000.0  # sys.setswitchinterval (Python default; 1000 measured worse)
    handoff_capacity: 256         # cycles queued for the publisher thread (full: dropped, counted)
    bus_log: ''                   # test aid (mock only): last frames on the bus, JSON, at exit
/**/hardware_bridge:
  ros__parameters:
    config_file: hardware_bridge.yaml   # CAN layout, calibration, checks
    interface: ''                 # '' = the file's (socketcan); virtual for tests
    channel: ''                   # '' = the file's (can0)
    composed_command_timeout_s: 0.05
