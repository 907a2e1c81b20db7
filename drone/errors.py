"""The project's exceptions.

Every error a user can cause (a bad STL, table, parameter, option or log) raises a `DroneError`
whose message names the file or field, what is wrong, and how to fix it. The CLI prints that
message on one line and exits non-zero; library code never prints and exits.
"""

from __future__ import annotations


class DroneError(Exception):
    """Base of all user-facing errors: `where` is the file or field, `problem` what is wrong."""

    def __init__(self, where: str, problem: str, fix: str = "") -> None:
        self.where = str(where)
        self.problem = problem
        self.fix = fix
        msg = f"{self.where}: {problem}"
        if fix:
            msg += f" ({fix})"
        super().__init__(msg)

    def __reduce__(self):  # picklable, so errors cross process pools (drone sweep)
        return (type(self), (self.where, self.problem, self.fix))


class ModelError(DroneError):
    """Bad model input: STL part, thrust table, parameter value or name."""


class ConfigError(DroneError):
    """Bad flight configuration: controller, mission, option or setpoint file."""


class LogError(DroneError):
    """Bad or unreadable flight log."""


class FirmwareError(DroneError):
    """Firmware generation or build failure."""


class Interrupted(KeyboardInterrupt):
    """SIGINT (Ctrl-C) or SIGTERM arrived: raised by the CLI's one signal handler for both, so
    a terminated flight unwinds like a Ctrl-C one (the log is closed complete) and the process
    exits 128 + signum (130, 143)."""

    def __init__(self, signum: int) -> None:
        import signal

        self.signum = int(signum)
        self.name = signal.Signals(self.signum).name
        super().__init__(self.name)
