"""A pseudo-terminal standing in for a USB serial port, with a stable symlink.

The device side (the simulator) holds the master; clients open the symlink with
pyserial as they would ``/dev/ttyUSB0``. :meth:`PtyPort.unplug` closes the pty as
a pulled cable would (the client's reads fail), :meth:`PtyPort.plug` makes a
new one behind the same symlink (the client reopens it).
"""

from __future__ import annotations

import os
import select
import threading
import tty
from pathlib import Path


class PtyPort:
    """Master side of a pty; the slave's name is published at ``link``."""

    def __init__(self, link: Path | None = None) -> None:
        self.link = link
        self._lock = threading.Lock()
        self._master = -1
        self._slave = -1
        self.plug()

    @property
    def path(self) -> str:
        """Path clients open: the symlink if one was asked for, else the pts."""
        return str(self.link) if self.link is not None else self._name

    @property
    def connected(self) -> bool:
        return self._master >= 0

    def plug(self) -> None:
        """Create the pty (again) and point the symlink at it."""
        with self._lock:
            if self._master >= 0:
                return
            master, slave = os.openpty()
            tty.setraw(slave)
            os.set_blocking(master, False)
            self._master, self._slave = master, slave
            self._name = os.ttyname(slave)
            if self.link is not None:
                tmp = self.link.with_name(self.link.name + ".tmp")
                tmp.unlink(missing_ok=True)
                tmp.symlink_to(self._name)
                os.replace(tmp, self.link)

    def unplug(self) -> None:
        """Close the pty: the client's open port now fails as a pulled cable does."""
        with self._lock:
            if self._master < 0:
                return
            if self.link is not None:
                self.link.unlink(missing_ok=True)
            os.close(self._master)
            os.close(self._slave)
            self._master = self._slave = -1

    def read(self, timeout_s: float) -> bytes:
        """Bytes the client wrote (b'' after ``timeout_s`` or while unplugged)."""
        fd = self._master
        if fd < 0:
            return b""
        try:
            ready, _, _ = select.select([fd], [], [], timeout_s)
            if not ready:
                return b""
            return os.read(fd, 4096)
        except (OSError, ValueError):
            return b""

    def write(self, data: bytes, timeout_s: float = 1.0) -> bool:
        """Send to the client; False if unplugged or the client stopped reading
        for ``timeout_s`` (the bytes are then lost, as on a real UART)."""
        view = memoryview(data)
        while view:
            fd = self._master
            if fd < 0:
                return False
            try:
                _, ready, _ = select.select([], [fd], [], timeout_s)
                if not ready:
                    return False
                n = os.write(fd, view)
            except BlockingIOError:
                continue
            except (OSError, ValueError):
                return False
            view = view[n:]
        return True

    def close(self) -> None:
        self.unplug()
