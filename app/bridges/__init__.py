"""Robot bridges: one interface (:class:`RobotBridge`), the twin (``sim``) and a real robot over
rosbridge (``rosbridge``). Modules are imported lazily so the rosbridge bridge never loads
pybullet."""

from sloshless.app.bridges.base import BridgeReading, BridgeStatus, RobotBridge

__all__ = ["BridgeReading", "BridgeStatus", "RobotBridge"]
