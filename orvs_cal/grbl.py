"""GRBL 1.1 CNC driver over pyserial.

Streaming uses GRBL's character-counting protocol (interface.md): the driver
keeps the bytes of every line not yet answered by ``ok``/``error`` and never
lets them exceed the controller's 127-byte receive buffer. Status comes from
the real-time ``?`` report. Alarms and errors are raised with GRBL's own
meaning (tables below, from GRBL's alarm_codes_en_US.csv / error_codes_en_US.csv).

A lost serial link (the port errors, or answers stop) raises :class:`LinkLost`;
:meth:`GrblDriver.reconnect` reopens the port. Positions are machine
coordinates in mm; moves use ``G53`` so work offsets cannot shift the bench.
"""

from __future__ import annotations

import re
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from orvs.errors import OrvsError

RX_BUFFER = 127

ALARMS: dict[int, str] = {
    1: "Hard limit triggered. Machine position is likely lost due to sudden and immediate "
    "halt. Re-homing is highly recommended.",
    2: "G-code motion target exceeds machine travel. Machine position safely retained. "
    "Alarm may be unlocked.",
    3: "Reset while in motion. Grbl cannot guarantee position. Lost steps are likely. "
    "Re-homing is highly recommended.",
    4: "Probe fail. The probe is not in the expected initial state before starting probe cycle.",
    5: "Probe fail. Probe did not contact the workpiece within the programmed travel.",
    6: "Homing fail. Reset during active homing cycle.",
    7: "Homing fail. Safety door was opened during active homing cycle.",
    8: "Homing fail. Cycle failed to clear limit switch when pulling off.",
    9: "Homing fail. Could not find limit switch within search distance.",
    10: "Homing fail. On dual axis machines, could not find the second limit switch for "
    "self-squaring.",
}

ERRORS: dict[int, str] = {
    1: "Expected command letter: G-code words consist of a letter and a value.",
    2: "Bad number format: missing or invalid G-code word value.",
    3: "Invalid statement: '$' system command not recognized or supported.",
    4: "Value < 0: negative value received for an expected positive value.",
    5: "Setting disabled: homing cycle is not enabled via settings.",
    6: "Value < 3 usec: minimum step pulse time must be greater than 3 usec.",
    7: "EEPROM read fail. Using defaults.",
    8: "Not idle: '$' command cannot be used unless Grbl is IDLE.",
    9: "G-code lock: G-code commands are locked out during alarm or jog state.",
    10: "Homing not enabled: soft limits cannot be enabled without homing.",
    11: "Line overflow: max characters per line exceeded. Line was not executed.",
    12: "Step rate > 30 kHz: a setting value makes the step rate exceed the maximum.",
    13: "Check door: safety door detected as opened.",
    14: "Line length exceeded: build info or startup line exceeded EEPROM line length.",
    15: "Travel exceeded: jog target exceeds machine travel. Jog ignored.",
    16: "Invalid jog command: no '=' or contains prohibited G-code.",
    17: "Setting disabled: laser mode requires PWM output.",
    20: "Unsupported command: unsupported or invalid G-code command in block.",
    21: "Modal group violation: more than one command from the same modal group.",
    22: "Undefined feed rate: feed rate has not yet been set or is undefined.",
    23: "G-code command in block requires an integer value.",
    24: "More than one G-code command that requires axis words found in block.",
    25: "Repeated G-code word found in block.",
    26: "No axis words found in block for G-code command or current modal state.",
    27: "Line number value is invalid.",
    28: "G-code command is missing a required value word.",
    29: "G59.x work coordinate systems are not supported.",
    30: "G53 only allowed with G0 and G1 motion modes.",
    31: "Axis words found in block when no command or modal state uses them.",
    32: "G2 and G3 arcs require at least one in-plane axis word.",
    33: "Motion command target is invalid.",
    34: "Arc radius value is invalid.",
    35: "G2 and G3 arcs require at least one in-plane offset word.",
    36: "Unused value words found in block.",
    37: "G43.1 dynamic tool length offset is not assigned to the tool length axis.",
    38: "Tool number greater than max supported value.",
}


class GrblAlarm(OrvsError):
    def __init__(self, code: int, where: str = "") -> None:
        self.code = code
        super().__init__(f"{where}GRBL ALARM:{code}: {ALARMS.get(code, 'unknown alarm')}")


class GrblErrorReply(OrvsError):
    def __init__(self, code: int, line: str) -> None:
        self.code = code
        super().__init__(f"GRBL error:{code} on {line!r}: {ERRORS.get(code, 'unknown error')}")


class LinkLost(OrvsError):
    pass


class ReplyTimeout(LinkLost):
    """No answer within the reply timeout (the link may be gone)."""


class Stalled(OrvsError):
    pass


@dataclass
class Status:
    """One parsed ``?`` report."""

    state: str  # Idle, Run, Hold, Jog, Alarm, Door, Check, Home, Sleep
    sub: int | None  # Hold:0 / Hold:1 etc.
    mpos: tuple[float, float, float]
    feed: float
    raw: str


_STATUS = re.compile(r"<([A-Za-z]+)(?::(\d+))?\|(.*)>")


def parse_status(line: str) -> Status | None:
    """Parse ``<State|MPos:x,y,z|FS:f,s|...>``; None if it is not one."""
    m = _STATUS.fullmatch(line.strip())
    if not m:
        return None
    fields = dict(f.split(":", 1) for f in m.group(3).split("|") if ":" in f)
    if "MPos" not in fields:
        return None
    try:
        x, y, z = (float(v) for v in fields["MPos"].split(",")[:3])
        feed = float(fields.get("FS", fields.get("F", "0")).split(",")[0])
    except ValueError:
        return None
    return Status(m.group(1), int(m.group(2)) if m.group(2) else None, (x, y, z), feed, line)


class GrblDriver:
    """One GRBL controller on a serial port.

    ``wait`` is how the driver lets time pass between status polls; on the
    bench it is the sensor link's wait (sensor time), by default wall-clock sleep.
    """

    def __init__(
        self,
        port: str,
        baud: int = 115200,
        reply_timeout_s: float = 5.0,
        wait: Callable[[float], None] | None = None,
    ) -> None:
        self.port = port
        self.baud = baud
        self.reply_timeout_s = reply_timeout_s
        self.wait = wait or time.sleep
        self.ser = None
        self._pending: deque[tuple[str, int]] = deque()
        self._buf = b""
        self.messages: list[str] = []
        self.alarm: int | None = None
        self.last_status: Status | None = None
        self.open()

    # --- port ------------------------------------------------------------
    def open(self) -> None:
        import serial

        try:
            self.ser = serial.Serial(self.port, self.baud, timeout=0.05, write_timeout=2.0)
        except (serial.SerialException, OSError) as exc:
            raise LinkLost(f"{self.port}: cannot open serial port: {exc}") from exc
        self._pending.clear()
        self._buf = b""

    def close(self) -> None:
        if self.ser is not None:
            try:
                self.ser.close()
            except OSError:
                pass
            self.ser = None

    def reconnect(self, within_s: float) -> None:
        """Reopen the port, retrying for ``within_s`` wall seconds; lines that were
        in flight are forgotten (the caller re-issues absolute moves)."""
        self.close()
        deadline = time.monotonic() + within_s
        while True:
            try:
                self.open()
                self.status()
                return
            except LinkLost:
                self.close()
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)

    def _write(self, data: bytes) -> None:
        import serial

        assert self.ser is not None
        try:
            self.ser.write(data)
        except (serial.SerialException, OSError) as exc:
            raise LinkLost(f"{self.port}: serial write failed: {exc}") from exc

    def _readline(self) -> str | None:
        """One complete line from the controller (None if none yet)."""
        import serial

        if self.ser is None:
            raise LinkLost(f"{self.port}: port closed")
        while b"\n" not in self._buf:
            try:
                chunk = self.ser.read(self.ser.in_waiting or 1)
            except (serial.SerialException, OSError, TypeError) as exc:
                raise LinkLost(f"{self.port}: serial read failed: {exc}") from exc
            if not chunk:
                return None
            self._buf += chunk
        line, self._buf = self._buf.split(b"\n", 1)
        return line.decode("ascii", "replace").strip()

    # --- incoming lines --------------------------------------------------
    def _handle(self, line: str) -> str | None:
        """Classify a pushed line; returns 'ok'/'error:N' replies, else None."""
        if not line:
            return None
        if line == "ok" or line.startswith("error:"):
            return line
        if line.startswith("ALARM:"):
            try:
                self.alarm = int(line[6:])
            except ValueError:
                self.alarm = -1
            return None
        if line.startswith("<"):
            st = parse_status(line)
            if st is not None:
                self.last_status = st
            return None
        if line.startswith("Grbl "):
            # banner: the controller reset; anything in flight is gone
            self._pending.clear()
        self.messages.append(line)
        return None

    def _pump(self, until: Callable[[], bool], timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not until():
            if self.alarm is not None:
                code, self.alarm = self.alarm, None
                self._pending.clear()
                raise GrblAlarm(code)
            line = self._readline()
            if line is None:
                if time.monotonic() > deadline:
                    raise ReplyTimeout(
                        f"{self.port}: no answer from GRBL for {timeout_s:.1f} s ({what})"
                    )
                continue
            reply = self._handle(line)
            if reply is not None and self._pending:
                sent, _ = self._pending.popleft()
                if reply.startswith("error:"):
                    raise GrblErrorReply(int(reply[6:]), sent)
        if self.alarm is not None:
            code, self.alarm = self.alarm, None
            self._pending.clear()
            raise GrblAlarm(code)

    # --- commands --------------------------------------------------------
    def send(self, line: str) -> None:
        """Queue one line under character counting (waits for buffer room)."""
        n = len(line) + 1
        if n > RX_BUFFER:
            raise OrvsError(f"G-code line longer than GRBL's buffer: {line!r}")
        self._pump(
            lambda: sum(k for _, k in self._pending) + n <= RX_BUFFER,
            self.reply_timeout_s,
            f"buffer room for {line!r}",
        )
        self._write(line.encode("ascii") + b"\n")
        self._pending.append((line, n))

    def sync(self, timeout_s: float | None = None) -> None:
        """Wait until every sent line has been answered."""
        self._pump(lambda: not self._pending, timeout_s or self.reply_timeout_s, "ok")

    def command(self, line: str, timeout_s: float | None = None) -> None:
        self.send(line)
        self.sync(timeout_s)

    def stream(self, lines: list[str]) -> None:
        for ln in lines:
            self.send(ln)
        self.sync()

    def status(self) -> Status:
        """Ask ``?`` and return the next report."""
        self.last_status = None
        self._write(b"?")
        self._pump(lambda: self.last_status is not None, self.reply_timeout_s, "status report")
        assert self.last_status is not None
        return self.last_status

    def soft_reset(self) -> None:
        self._write(b"\x18")
        self._pending.clear()
        self._pump(
            lambda: any(m.startswith("Grbl ") for m in self.messages[-3:]),
            self.reply_timeout_s,
            "banner after reset",
        )

    def feed_hold(self) -> None:
        self._write(b"!")

    def resume(self) -> None:
        self._write(b"~")

    def unlock(self) -> None:
        self.command("$X")

    def home(self, max_s: float = 300.0, poll_s: float = 0.1) -> None:
        """``$H``; its ``ok`` comes when homing is done, up to ``max_s`` of
        ``wait``'s time (the sensor keeps being read meanwhile)."""
        self.send("$H")
        waited = 0.0
        assert self.ser is not None
        self.ser.timeout = 0.001  # only look at what has arrived between waits
        try:
            while True:
                try:
                    self._pump(lambda: not self._pending, 0.0, "homing")
                    return
                except ReplyTimeout:
                    if waited > max_s:
                        raise
                self.wait(poll_s)
                waited += poll_s
        finally:
            self.ser.timeout = 0.05

    def move_to(self, x_mm: float, y_mm: float, feed_mm_min: float) -> None:
        """Absolute machine-coordinate move (returns once GRBL has queued it)."""
        self.command(f"G53 G1 X{x_mm:.3f} Y{y_mm:.3f} F{feed_mm_min:.0f}")

    def wait_idle(
        self,
        target: tuple[float, float] | None,
        poll_s: float,
        max_s: float,
        tol_mm: float = 0.01,
    ) -> Status:
        """Poll ``?`` every ``poll_s`` (of ``wait``'s time) until Idle at ``target``.
        Raises :class:`Stalled` if motion has not finished within ``max_s`` of that
        time, :class:`GrblAlarm` on an alarm."""
        waited = 0.0
        last = None
        still = 0.0
        still_wall = time.monotonic()
        while True:
            st = self.status()
            if st.state == "Alarm":
                raise GrblAlarm(self.alarm or 0, "CNC in alarm state: ")
            at = target is None or (
                abs(st.mpos[0] - target[0]) <= tol_mm and abs(st.mpos[1] - target[1]) <= tol_mm
            )
            if st.state == "Idle" and at:
                return st
            if st.state == "Idle" and target is not None:
                raise OrvsError(
                    f"CNC idle at X{st.mpos[0]:.3f} Y{st.mpos[1]:.3f}, not at the target "
                    f"X{target[0]:.3f} Y{target[1]:.3f}"
                )
            if last is not None and st.mpos == last and st.state == "Run":
                still += poll_s
            else:
                still, still_wall = 0.0, time.monotonic()
            last = st.mpos
            # a stall: GRBL says Run but the position has not moved for 2 s of the
            # bench's time and of the wall clock (buffered sensor data cannot fake it)
            stalled = still > max(2.0, 20 * poll_s) and time.monotonic() - still_wall > 2.0
            if waited > max_s or stalled:
                raise Stalled(
                    f"CNC stalled: state {st.state} at X{st.mpos[0]:.3f} Y{st.mpos[1]:.3f} "
                    f"after {waited:.1f} s, target not reached"
                )
            self.wait(poll_s)
            waited += poll_s
