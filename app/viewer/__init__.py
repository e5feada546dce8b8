"""The viser 3D view of the running robot, on its own port (see :class:`Viewer`)."""

from sloshless.app.viewer.server import Viewer

__all__ = ["Viewer"]
