"""Steering a robot from another process or language: sessions, ``contiplan serve``, a client.

See docs/serving.md.
"""

from contiplan.errors import ServingError
from contiplan.serving.client import Client
from contiplan.serving.server import CurveKeys, Server
from contiplan.serving.session import Session, SessionStep

__all__ = ["Client", "CurveKeys", "Server", "ServingError", "Session", "SessionStep"]
