"""The one error family of puppet: every failure a user can meet is a ``PuppetError``."""
from __future__ import annotations

from collections.abc import Iterable


def _choices(choices: Iterable[object] | None) -> str:
    if choices is None:
        return ""
    items = [str(c) for c in choices]
    return f" (valid choices: {', '.join(items)})" if items else " (there are no valid choices)"


class PuppetError(Exception):
    """Root of every error puppet raises on purpose."""


class ConfigError(PuppetError, ValueError):
    """A rig, script or mapping file is malformed.

    The message always names the file, the key path inside it and the problem, e.g.
    ``rig.yaml: joints.elbow.parent: unknown joint 'uper_arm' (valid choices: base, upper_arm)``.
    """

    def __init__(self, file: str, key: str, problem: str, choices: Iterable[object] | None = None,
                 line: int | None = None) -> None:
        self.file = str(file)
        self.key = key
        self.problem = problem
        self.line = line
        where = self.file if line is None else f"{self.file}:{line}"
        super().__init__(f"{where}: {key}: {problem}{_choices(choices)}" if key else
                         f"{where}: {problem}{_choices(choices)}")


class RigError(ConfigError):
    """A rig file (YAML or URDF) is invalid."""


class ScriptError(ConfigError):
    """A motion script is invalid."""


class MotionError(PuppetError, ValueError):
    """Bad input to the motion or puppeteering math (curves, easings, axis remaps) called directly."""


class KinematicsError(PuppetError, ValueError):
    """Bad input to FK, Jacobians or IK: unknown frame names, wrong shapes, NaN/inf targets."""


class UnknownNameError(KinematicsError, KeyError):
    """A frame, DoF, pose or effector name that does not exist."""

    def __init__(self, what: str, name: str, choices: Iterable[object]) -> None:
        self.what, self.name = what, name
        super().__init__(f"unknown {what} {name!r}{_choices(sorted(map(str, choices)))}")

    def __str__(self) -> str:  # KeyError would otherwise repr() the message
        return str(self.args[0])


class BusError(PuppetError):
    """Anything that went wrong on a servo bus."""


class BusInitError(BusError):
    """The port could not be opened or configured."""


class ServoStateError(BusInitError):
    """A servo's stored state (EEPROM: offset, limits, direction, mode) is not what the rig and its calibration
    expect; the message names the servo, the register, both values and the fix."""


class PortBusyError(BusInitError):
    """The serial port is held by another process (the message names it)."""


class BusOperationError(BusError):
    """A transaction failed (corrupt reply, port gone, SDK failure)."""


class BusTimeoutError(BusError, TimeoutError):
    """A servo did not answer within the timeout."""


class ServoStatusError(BusError):
    """A servo answered with an error in its status packet (decoded)."""

    def __init__(self, bus: str, servo_id: int, error: int, meaning: str) -> None:
        self.bus, self.servo_id, self.error, self.meaning = bus, servo_id, error, meaning
        super().__init__(f"bus {bus!r} servo {servo_id}: status error 0x{error:02X}: {meaning}")


class SafetyError(PuppetError):
    """The safety layer refused to do something (e-stop engaged, unsafe configuration)."""


class EmergencyStop(SafetyError):
    """The emergency stop is engaged: no goal is sent until it is released."""


class RemoteError(BusError):
    """A remote rig (``zenoh:NAME``) could not be reached, did not answer in time, or failed in a way that is
    not itself a puppet error (the message names the daemon and what was asked)."""
