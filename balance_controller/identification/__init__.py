"""Identification of the robot's gravity load from what the balance loop measures."""

from balance_controller.identification.hold import HoldEstimate, HoldIdentifier, excitation_rad

__all__ = ['HoldEstimate', 'HoldIdentifier', 'excitation_rad']
