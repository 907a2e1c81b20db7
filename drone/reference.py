"""Live references: the drone side of RollingSpiderEdu's (RSE's) reference-value protocol, and a
server for it.

RSE's drone connects over TCP to a reference-value server (port 12345: RSE
MIT_MatlabToolbox/trunk/embcode/rsedu_control.c lines 986-1010) and, every cycle, reads
without blocking whatever arrived: five integers "run pitch roll yaw alt" (line 1296), angles
as 10000 + 1000 x rad (lines 1297-1299), the altitude in cm along NED z (negative up), taken
only when >= -4 m (lines 1300-1303). With no attitude reference (pitch = roll = 0) it holds
its position, else it flies the angles (lines 1306-1311). RSE's server
(trunk/utils/ReferenceValueServer/ReferenceValueServer.c) sends one such message per key:
d/a roll +-0.05 rad, w/s pitch -+0.05 rad, i/k altitude up/down 0.2 m, y/h up/down 0.6 m, j/l
yaw -+0.2 rad, r level, e exit (lines 129-140), angles limited to +-0.5 rad and the altitude to
0.6..2.7 m (lines 74-76, 143-153).

Here `ReferenceClient` is that drone side (it also reads messages ended by a newline, as
`ReferenceServer` sends them), `LiveMission` lays the latest reference over a mission's hover
phases (altitude, yaw, and x/y position hold or attitude), and `ReferenceServer` is the
keyboard server (`drone reference-server`). run = 0 (RSE: stop) lands: the altitude reference
goes to the floor for the rest of the mission; so does a server that closes the connection.
"""

from __future__ import annotations

import math
import select
import socket
from dataclasses import dataclass

import numpy as np

from drone.errors import ConfigError
from drone.signals import MODE_ATTITUDE, MODE_POSITION, SETPOINT_EXTRAS

PORT = 12345  # RSE's reference-value server port
ANGLE_OFFSET = 10000  # angles travel as ANGLE_OFFSET + ANGLE_SCALE x rad
ANGLE_SCALE = 1000.0
ALT_SCALE = 100.0  # the altitude travels in cm, NED z (negative up)
ALT_MAX_M = 4.0  # the drone takes altitudes up to this (NED z >= -4 m)
ANGLE_MAX_RAD = 1.0  # roll and pitch references limited to the missions' envelope, rad
MAX_LINE = 128  # bytes: a longer message is not a reference (discarded)
MAX_READ = 65536  # bytes read per poll at most (a flooding server cannot stall the loop)
MAX_EVENTS = 200  # reference changes listed as events at most
# RSE's server: key -> (field, step); altitude in m up (RSE's NED steps negated)
KEYS = {"d": ("roll_rad", 0.05), "a": ("roll_rad", -0.05), "w": ("pitch_rad", -0.05),
        "s": ("pitch_rad", 0.05), "i": ("alt_m", 0.2), "y": ("alt_m", 0.6),
        "k": ("alt_m", -0.2), "h": ("alt_m", -0.6), "j": ("yaw_rad", -0.2),
        "l": ("yaw_rad", 0.2)}
SERVER_ANGLE_LIMIT_RAD = 0.5  # RSE's server limits
SERVER_ALT_MIN_M, SERVER_ALT_MAX_M = 0.6, 2.7
SERVER_START_ALT_M = 1.1  # RSE's server starts at 1.1 m


@dataclass(frozen=True)
class Reference:
    run: int = 1
    pitch_rad: float = 0.0
    roll_rad: float = 0.0
    yaw_rad: float = 0.0
    alt_m: float = 1.1  # up

    def encode(self) -> bytes:
        """The protocol's line (rounded to the protocol's resolution, then a newline)."""
        def ang(a):
            return ANGLE_OFFSET + int(round(a * ANGLE_SCALE))
        return (f"{int(self.run)} {ang(self.pitch_rad)} {ang(self.roll_rad)} "
                f"{ang(self.yaw_rad)} {int(round(-self.alt_m * ALT_SCALE))}\n").encode()


def parse(text: str, previous: Reference | None = None) -> Reference:
    """A message "run pitch roll yaw alt" (integers) as a Reference; ValueError if it is not
    one. An altitude above ALT_MAX_M keeps the previous one (RSE's rule)."""
    parts = text.split()
    if len(parts) != 5:
        raise ValueError(f"{len(parts)} fields, not 5 (run pitch roll yaw alt)")
    run, pitch, roll, yaw, alt_cm = (int(p) for p in parts)
    alt = -alt_cm / ALT_SCALE
    if alt > ALT_MAX_M:
        alt = previous.alt_m if previous is not None else Reference().alt_m
    return Reference(run, (pitch - ANGLE_OFFSET) / ANGLE_SCALE, (roll - ANGLE_OFFSET) / ANGLE_SCALE,
                     (yaw - ANGLE_OFFSET) / ANGLE_SCALE, alt)


def split_address(text: str, where: str = "--reference") -> tuple[str, int]:
    """"HOST:PORT" or "HOST" (port 12345) -> (host, port)."""
    host, sep, port = str(text).rpartition(":")
    if not sep:
        host, port = str(text), str(PORT)
    try:
        p = int(port)
    except ValueError:
        p = -1
    if not host or not 0 < p < 65536:
        raise ConfigError(where, f"{text!r} is not HOST:PORT", "e.g. 127.0.0.1:12345")
    return host, p


class ReferenceClient:
    """The drone side: connects (within `timeout_s`), then `poll()` never blocks."""

    def __init__(self, host: str, port: int = PORT, timeout_s: float = 5.0,
                 where: str = "--reference") -> None:
        try:
            self.sock = socket.create_connection((host, port), timeout=timeout_s)
        except OSError as exc:
            raise ConfigError(where, f"cannot connect to the reference server at {host}:{port} "
                              f"({exc.strerror or exc})", "start `drone reference-server`, or "
                              "RSE's ReferenceValueServer, first") from None
        self.sock.setblocking(False)
        self.buf = b""
        self.closed = False
        self.latest: Reference | None = None
        self.rejected = 0  # messages that were not references

    def poll(self) -> list[Reference]:
        """The references that arrived since the last poll (at most MAX_READ bytes read)."""
        got: list[Reference] = []
        if self.closed:
            return got
        read = 0
        while read < MAX_READ:
            try:
                ready, _, _ = select.select([self.sock], [], [], 0.0)
                if not ready:
                    break
                chunk = self.sock.recv(4096)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                chunk = b""
            if not chunk:
                self.closed = True
                break
            read += len(chunk)
            self.buf += chunk
            if b"\n" not in self.buf and len(self.buf.split()) == 5:
                self.buf += b"\n"  # RSE's server: one message per send, no newline
            *lines, self.buf = self.buf.split(b"\n")
            for line in lines:
                self._take(line, got)
            if len(self.buf) > MAX_LINE:
                self.buf, self.rejected = b"", self.rejected + 1
        return got

    def _take(self, line: bytes, got: list) -> None:
        if not line.strip():
            return
        try:
            if len(line) > MAX_LINE:
                raise ValueError("too long")
            ref = parse(line.decode("ascii"), self.latest)
        except (ValueError, UnicodeDecodeError):
            self.rejected += 1
            return
        self.latest = ref
        got.append(ref)

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass


_COL = {f: 6 + i for i, f in enumerate(SETPOINT_EXTRAS)}  # setpoint_block columns


class LiveMission:
    """A mission whose hover phases fly the latest live reference: altitude and yaw from it,
    x and y holding the mission's position (position mode) while it gives no attitude
    (pitch = roll = 0, RSE's rule) else flying its pitch and roll (attitude mode). Polled once
    per `setpoint` / `setpoint_block` call; `events` lists the changes (t_s, text) (the flight
    loop hands it its own list, so they are logged as they happen)."""

    def __init__(self, base, client: ReferenceClient) -> None:
        self.base, self.client = base, client
        self.ref: Reference | None = None
        self.landing = False
        self.events: list[tuple[float, str]] = []

    def __getattr__(self, name):  # duration_s, steps, times, phases, name, phase_at ...
        return getattr(self.base, name)

    def _update(self, t_s: float) -> None:
        for ref in self.client.poll():
            if ref == self.ref:
                continue
            self.ref = ref
            if ref.run == 0 and not self.landing:
                self.landing = True
                self._note(t_s, "reference server: run 0 (stop): landing")
            elif not self.landing:
                self._note(t_s, f"reference: alt {ref.alt_m:.2f} m, yaw {ref.yaw_rad:.3f} rad, "
                                f"pitch {ref.pitch_rad:.3f} rad, roll {ref.roll_rad:.3f} rad")
        if self.client.closed and not self.landing:
            self.landing = True
            self._note(t_s, "reference server closed the connection: landing")

    def _note(self, t_s: float, text: str) -> None:
        if len(self.events) < MAX_EVENTS:
            self.events.append((t_s, text))
        elif len(self.events) == MAX_EVENTS:
            self.events.append((t_s, "further reference changes not listed"))

    def _values(self):
        """(alt, roll, pitch, yaw, attitude) to lay over hover rows; None: the mission's own."""
        r = self.ref
        if self.landing:
            return 0.0, 0.0, 0.0, None, False
        if r is None:
            return None
        lim = ANGLE_MAX_RAD
        roll, pitch = min(max(r.roll_rad, -lim), lim), min(max(r.pitch_rad, -lim), lim)
        yaw = math.remainder(r.yaw_rad, 2.0 * math.pi)
        yaw = -math.pi if yaw >= math.pi else yaw
        return max(r.alt_m, 0.0), roll, pitch, yaw, (roll != 0.0 or pitch != 0.0)

    def setpoint(self, t_s: float):
        self._update(t_s)
        sp = self.base.setpoint(t_s)
        v = self._values()
        if v is None or sp.phase != "hover":
            return sp
        alt, roll, pitch, yaw, att = v
        sp.alt_m, sp.roll_rad, sp.pitch_rad = alt, roll, pitch
        if yaw is not None:
            sp.yaw_rad = yaw
        sp.mode_x = sp.mode_y = MODE_ATTITUDE if att else MODE_POSITION
        return sp

    def setpoint_block(self, k0: int, n: int, dt_s: float):
        self._update(k0 * dt_s)
        out, changes = self.base.setpoint_block(k0, n, dt_s)
        v = self._values()
        if v is None or not n:
            return out, changes
        b = self.base
        t = np.arange(k0, k0 + n, dtype=np.float64) * dt_s
        seg = np.maximum(np.searchsorted(np.asarray(b.times), t, side="right") - 1, 0)
        hover = (np.asarray(b.phases, dtype=object)[seg] == "hover") & (t < b.duration_s)
        alt, roll, pitch, yaw, att = v
        out[hover, 0], out[hover, 1], out[hover, 2] = alt, roll, pitch
        if yaw is not None:
            out[hover, 3] = yaw
        mode = MODE_ATTITUDE if att else MODE_POSITION
        out[hover, _COL["mode_x"]] = mode
        out[hover, _COL["mode_y"]] = mode
        return out, changes

    def close(self) -> None:
        self.client.close()


class ReferenceServer:
    """RSE's keyboard reference server: listens, accepts one drone, sends the reference after
    every key (`key`), `close()` sends run 0."""

    def __init__(self, host: str = "127.0.0.1", port: int = PORT) -> None:
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.listener.bind((host, port))
        except OSError as exc:
            self.listener.close()
            raise ConfigError("--port", f"cannot listen on {host}:{port} ({exc.strerror or exc})",
                              "choose a free port, or stop the other server") from None
        self.listener.listen(1)
        self.address = self.listener.getsockname()
        self.conn: socket.socket | None = None
        self.ref = Reference(alt_m=SERVER_START_ALT_M)

    def accept(self, timeout_s: float | None = None) -> bool:
        """Wait for the drone (at most `timeout_s`); True when connected."""
        self.listener.settimeout(timeout_s)
        try:
            self.conn, _ = self.listener.accept()
        except socket.timeout:
            return False
        return True

    def key(self, ch: str) -> Reference:
        """Apply one key of RSE's server and send the reference; 'e' ends (run 0)."""
        r = self.ref
        if ch in KEYS:
            fld, step = KEYS[ch]
            r = Reference(**{**r.__dict__, fld: getattr(r, fld) + step})
        elif ch == "r":
            r = Reference(r.run, 0.0, 0.0, r.yaw_rad, r.alt_m)
        elif ch == "e":
            r = Reference(0, r.pitch_rad, r.roll_rad, r.yaw_rad, r.alt_m)
        else:
            return r
        a = SERVER_ANGLE_LIMIT_RAD
        alt = min(max(r.alt_m, SERVER_ALT_MIN_M), SERVER_ALT_MAX_M)
        self.ref = Reference(r.run, min(max(r.pitch_rad, -a), a), min(max(r.roll_rad, -a), a),
                             r.yaw_rad, alt)
        self.send(self.ref)
        return self.ref

    def send(self, ref: Reference) -> None:
        if self.conn is not None:
            self.conn.sendall(ref.encode())

    def close(self) -> None:
        for s in (self.conn, self.listener):
            if s is not None:
                try:
                    s.close()
                except OSError:
                    pass
