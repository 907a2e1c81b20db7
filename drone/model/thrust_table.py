"""The thrust-stand table: motor command -> thrust per motor and rotor speed.

Interpolation is piecewise linear between the measured rows: monotone (so it never invents a
bump the stand did not see), exactly invertible (the mixer needs command(thrust)), cheap in plain
Python at 200 Hz, and what the fixed-point firmware can do with a table and no divide. Outside
the measured range the end segments are extended linearly to the firmware's 0..500 range and
thrust is floored at 0.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

from drone.errors import ModelError
from drone.model import cycle

COLUMNS = ("command", "thrust_per_motor_n", "rotor_hz")
COMMAND_MAX = 500.0


@dataclass(frozen=True)
class ThrustTable:
    command: tuple[float, ...]  # firmware motor units, strictly increasing
    thrust_n: tuple[float, ...]  # thrust per motor, N, strictly increasing
    rotor_hz: tuple[float, ...]  # propeller revolutions per second, strictly increasing
    source: str = "<memory>"

    @classmethod
    def load(cls, path: str | Path) -> "ThrustTable":
        path = Path(path)
        if not path.is_file():
            raise ModelError(path, "thrust table not found", "give the path of a CSV file")
        try:
            with path.open(newline="") as f:
                rows = list(csv.DictReader(f))
        except (UnicodeDecodeError, csv.Error) as exc:
            raise ModelError(path, f"not a readable CSV file ({exc})", "save it as UTF-8 CSV") from None
        if not rows:
            raise ModelError(path, "thrust table is empty", f"it needs columns {', '.join(COLUMNS)}")
        missing = [c for c in COLUMNS if c not in rows[0]]
        if missing:
            raise ModelError(path, f"missing column(s) {', '.join(missing)}",
                             f"the header must name {', '.join(COLUMNS)}")
        cols: dict[str, list[float]] = {c: [] for c in COLUMNS}
        for i, row in enumerate(rows, start=2):
            for c in COLUMNS:
                try:
                    cols[c].append(float(row[c]))
                except (TypeError, ValueError):
                    raise ModelError(f"{path}:{i}", f"column {c!r} is not a number: {row[c]!r}",
                                     "fix that row") from None
        return cls.from_columns(cols["command"], cols["thrust_per_motor_n"], cols["rotor_hz"],
                                source=str(path))

    @classmethod
    def from_columns(cls, command, thrust_n, rotor_hz, source: str = "<memory>") -> "ThrustTable":
        t = cls(tuple(map(float, command)), tuple(map(float, thrust_n)),
                tuple(map(float, rotor_hz)), source)
        t.validate()
        return t

    def validate(self) -> None:
        n = len(self.command)
        if n < 3:
            raise ModelError(self.source, f"thrust table has {n} row(s)", "it needs at least 3")
        if not (len(self.thrust_n) == len(self.rotor_hz) == n):
            raise ModelError(self.source, "columns differ in length", "give every row all columns")
        for name, col in (("command", self.command), ("thrust_per_motor_n", self.thrust_n),
                          ("rotor_hz", self.rotor_hz)):
            for i, v in enumerate(col):
                if not math.isfinite(v):
                    raise ModelError(f"{self.source}:{i + 2}", f"{name} is {v}", "measure it again")
                if v < 0:
                    raise ModelError(f"{self.source}:{i + 2}", f"{name} is negative ({v})",
                                     "thrust, speed and command are >= 0")
            for i in range(1, n):
                if not col[i] > col[i - 1]:
                    raise ModelError(f"{self.source}:{i + 2}",
                                     f"{name} is not increasing ({col[i - 1]} then {col[i]})",
                                     "the table must be monotonic; sort it or drop the bad row")
        if self.command[-1] > COMMAND_MAX:
            raise ModelError(self.source, f"command {self.command[-1]} exceeds {COMMAND_MAX:g}",
                             "commands are firmware units 0..500")

    # --- evaluation (plain floats, hot path) -------------------------------------------------
    @staticmethod
    def _interp(xs: tuple[float, ...], ys: tuple[float, ...], x: float) -> float:
        return cycle.table_interp(xs, ys, len(xs), x)

    def thrust(self, command: float) -> float:
        """Thrust per motor (N) at a command (0..500 units), at the table's voltage."""
        if command <= 0.0:
            return 0.0
        v = self._interp(self.command, self.thrust_n, command)
        return v if v > 0.0 else 0.0

    def command_for_thrust(self, thrust_n: float) -> float:
        """The command (units, unclamped) that gives `thrust_n` per motor: the exact inverse."""
        if thrust_n <= 0.0:
            return 0.0
        return self._interp(self.thrust_n, self.command, thrust_n)

    def rotor_speed(self, command: float) -> float:
        """Steady rotor speed (rad/s, unsigned) at a command, at the table's voltage.

        Below the first row the speed falls linearly to 0 at command 0."""
        return cycle.rotor_speed(self.command, self.rotor_hz, len(self.command), command)

    def thrust_for_rotor_speed(self, omega_rad_s: float) -> float:
        """Thrust (N) of a rotor spinning at |omega| (rad/s), by the table's thrust-speed pairs."""
        return cycle.thrust_for_rotor_speed(self.rotor_hz, self.thrust_n, len(self.rotor_hz),
                                            omega_rad_s)

    # --- inverses used by the motor model and hover_command (added for the plant) ------------
    def rotor_speed_for_thrust(self, thrust_n: float) -> float:
        """Rotor speed (rad/s) that gives `thrust_n`: the inverse of thrust_for_rotor_speed."""
        if thrust_n <= 0.0:
            return 0.0
        if thrust_n < self.thrust_n[0]:
            return 2.0 * math.pi * self.rotor_hz[0] * math.sqrt(thrust_n / self.thrust_n[0])
        return 2.0 * math.pi * self._interp(self.thrust_n, self.rotor_hz, thrust_n)

    def command_for_rotor_speed(self, omega_rad_s: float) -> float:
        """The command (units, unclamped) whose steady speed at the table's voltage is omega:
        the inverse of rotor_speed."""
        hz = abs(omega_rad_s) / (2.0 * math.pi)
        if hz <= 0.0:
            return 0.0
        if hz < self.rotor_hz[0]:
            return self.command[0] * hz / self.rotor_hz[0]
        return self._interp(self.rotor_hz, self.command, hz)
