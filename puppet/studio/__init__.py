"""puppet studio: see and steer the puppet live in a browser (``puppet studio RIG``; the ``studio`` extra).

``ControlLoop`` owns the ``LiveRig`` in one thread (every goal through the safety layer); ``Studio`` serves the
page with viser (3D scene, per-tab panels, one tab in control); ``TokenGate`` guards it with ``--token``.
"""
from puppet.studio.control import ControlLoop, Snapshot

__all__ = ["ControlLoop", "Snapshot"]
