"""Many puppets, many hosts: a rig daemon (``puppet serve``), a remote ``LiveRig`` (``zenoh:NAME``) and
synchronised shows (``puppet show``) over Eclipse Zenoh (the ``remote`` extra). See docs/remote.md."""
from __future__ import annotations

from puppet.remote.wire import DEFAULT_ENDPOINT, SCHEMA_VERSION

__all__ = ["DEFAULT_ENDPOINT", "SCHEMA_VERSION"]
