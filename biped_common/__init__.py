"""The ground floor both packages stand on: joints, validation, config files, messages, model.

`balance_controller` (the controller) and `hardware_bridge` (the boards, the mock) import
from here; nothing here imports either of them. rclpy only in `biped_common.nodes`.
"""
