"""Compatibility re-export: the hardware drivers' config dataclasses live in
``miscgrasp_drake.driver_configs``, beside the scenario that selects them by tag."""

from miscgrasp_drake.driver_configs import (  # noqa: F401
    HARDWARE_DRIVERS,
    SERVOJ_GAIN_RANGE,
    SERVOJ_LOOKAHEAD_RANGE,
    PoseConfig,
    RealSenseDriver,
    RobotiqModbusDriver,
    Ur5RtdeDriver,
)

__all__ = ["HARDWARE_DRIVERS", "SERVOJ_GAIN_RANGE", "SERVOJ_LOOKAHEAD_RANGE", "PoseConfig",
           "RealSenseDriver", "RobotiqModbusDriver", "Ur5RtdeDriver"]
