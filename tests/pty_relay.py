"""A serial line between two programs, made of two pseudo-terminal pairs (a helper, not a test module).

Each program opens its own pty slave (`PtyRelay.paths`, e.g. /dev/pts/7 and /dev/pts/8) as a serial
device, exactly as it would open /dev/ttyTHS1; the relay holds both masters and copies the bytes
across, one thread per direction, paced at the line's rate (10 bits per byte: 8N1), so what does
not fit the baud rate queues up as it would on a UART. A reader that lags (a loaded machine) is
waited for up to 1 s, as flow control would; only then are bytes dropped and counted. A pty itself ignores its baud setting, so
the relay reads each side's termios speed and reports it: that shows both programs set the rate
they were told.

    relay = PtyRelay(921600).start()
    a, b = relay.paths          # plant --connect a,921600 ; companion --connect b,921600
    ...
    relay.stats()               # bytes each way, the speeds each side set, bytes dropped
    relay.close()
"""
from __future__ import annotations

import errno
import os
import pty
import select
import termios
import threading
import time
import tty

CHUNK = 256          # bytes written at a time: at 921600 baud, 2.8 ms of line


def _speed_baud(fd: int) -> int | None:
    """The output speed the program on this pty set, as a number (None if unknown)."""
    try:
        ospeed = termios.tcgetattr(fd)[5]
    except termios.error:
        return None
    for name in dir(termios):
        if name.startswith("B") and name[1:].isdigit() and getattr(termios, name) == ospeed:
            return int(name[1:])
    return None


class PtyRelay:
    def __init__(self, baud: int):
        self.baud = baud
        self._pairs = [pty.openpty(), pty.openpty()]     # (master, slave) each; we keep the slaves
        for master, slave in self._pairs:                # open so a closing program is no EIO
            os.set_blocking(master, False)
            # raw from the start, as a UART is: bytes queued before a program opens its side are
            # not cooked (CR -> NL, echo) by the default line discipline
            tty.setraw(slave)
        self.paths = tuple(os.ttyname(slave) for _, slave in self._pairs)
        self.bytes = [0, 0]          # forwarded side 0 -> 1, side 1 -> 0
        self.dropped = [0, 0]        # the far side's buffer stayed full for 1 s (an overrun)
        self.speeds = [set(), set()]  # the speeds seen on each side's termios while running
        self.last_speed = [None, None]
        self._stop = threading.Event()
        self._threads = []

    def start(self) -> "PtyRelay":
        for src in (0, 1):
            th = threading.Thread(target=self._pump, args=(src,), daemon=True, name=f"pty-{src}")
            th.start()
            self._threads.append(th)
        return self

    def _pump(self, src: int) -> None:
        m_in, s_in = self._pairs[src]
        m_out, s_out = self._pairs[1 - src]
        byte_s = 10.0 / self.baud
        wire_free = time.monotonic()          # when the line is free to carry the next byte
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([m_in], [], [], 0.05)
            except (OSError, ValueError):
                return
            sp = _speed_baud(s_in)
            if sp is not None:
                self.speeds[src].add(sp)
                self.last_speed[src] = sp
            if not ready:
                continue
            try:
                data = os.read(m_in, 4096)
            except BlockingIOError:
                continue
            except OSError as exc:
                if exc.errno == errno.EIO:    # nobody on the slave right now
                    time.sleep(0.01)
                    continue
                return
            for i in range(0, len(data), CHUNK):
                part = data[i:i + CHUNK]
                now = time.monotonic()
                wire_free = max(wire_free, now) + len(part) * byte_s
                if wire_free - now > 0.001:
                    time.sleep(wire_free - now)
                n = self._write(m_out, part)
                if n < 0:
                    return
                self.bytes[src] += n
                self.dropped[src] += len(part) - n

    @staticmethod
    def _write(fd: int, data: bytes, wait_s: float = 1.0) -> int:
        """Write all of data, waiting up to wait_s for a reader that lags (a loaded machine) as
        flow control would; what still does not fit is dropped (an overrun). -1: fd closed."""
        done, end = 0, time.monotonic() + wait_s
        while done < len(data):
            try:
                done += os.write(fd, data[done:])
            except BlockingIOError:
                left = end - time.monotonic()
                if left <= 0:
                    break
                select.select([], [fd], [], left)
            except OSError:
                return -1
        return done

    def stats(self) -> dict:
        return {"bytes": list(self.bytes), "dropped": list(self.dropped),
                "speeds": [sorted(s) for s in self.speeds],
                "last_speed": list(self.last_speed)}

    def close(self) -> None:
        self._stop.set()
        for th in self._threads:
            th.join(1.0)
        for master, slave in self._pairs:
            for fd in (master, slave):
                try:
                    os.close(fd)
                except OSError:
                    pass
