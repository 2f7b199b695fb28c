"""sd_notify(3) for a Type=notify service: READY=1, STATUS=, STOPPING=1 and the watchdog's WATCHDOG=1,
as datagrams on the unix socket systemd names in $NOTIFY_SOCKET ('@...' = abstract namespace).

Our own few lines rather than the `sdnotify` package: that package reads only NOTIFY_SOCKET (the
watchdog period, WATCHDOG_USEC / WATCHDOG_PID, is ours to read anyway) and swallows every error
with a bare except; here a failed send is counted (`errors`) and never raises into the loop.
Outside systemd (no NOTIFY_SOCKET) every call is a no-op returning False.
"""
from __future__ import annotations

import os
import socket


class SystemdNotifier:
    def __init__(self, env=None):
        env = os.environ if env is None else env
        addr = env.get("NOTIFY_SOCKET", "")
        self.address = ("\0" + addr[1:]) if addr.startswith("@") else addr
        self.enabled = addr.startswith(("/", "@"))
        self.errors = 0
        self.last_error = ""
        self._sock = None
        if self.enabled:
            # non-blocking: a manager slow to read (its queue holds ~10 datagrams) must never
            # stall the control loop; a datagram that does not fit is counted in `errors`
            self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC
                                       | socket.SOCK_NONBLOCK)
        # the watchdog is ours if WATCHDOG_USEC is set and WATCHDOG_PID (if set) is our pid
        usec, pid = env.get("WATCHDOG_USEC", ""), env.get("WATCHDOG_PID", "")
        mine = not pid or (pid.isdigit() and int(pid) == os.getpid())
        self.watchdog_s = int(usec) * 1e-6 if usec.isdigit() and int(usec) > 0 and mine else None

    def notify(self, *fields: str) -> bool:
        """Send 'A=1\\nB=2' in one datagram; True if it went."""
        if self._sock is None:
            return False
        msg = "\n".join(f.replace("\n", " ") for f in fields).encode("utf-8", "replace")
        try:
            self._sock.sendto(msg, self.address)
            return True
        except OSError as exc:
            self.errors += 1
            self.last_error = str(exc)
            return False

    def ready(self, status: str = "") -> bool:
        return self.notify("READY=1", *([f"STATUS={status}"] if status else []))

    def status(self, status: str) -> bool:
        return self.notify(f"STATUS={status}")

    def stopping(self, status: str = "") -> bool:
        """STOPPING=1: systemd stops the watchdog and gives us TimeoutStopSec to finish."""
        return self.notify("STOPPING=1", *([f"STATUS={status}"] if status else []))

    def watchdog(self) -> bool:
        return self.notify("WATCHDOG=1")

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None


class WatchdogFeeder:
    """Feed the watchdog from the control loop: `feed(now_s)` on every loop tick sends WATCHDOG=1
    at most every `watchdog_s / 2` (sd_watchdog_enabled(3)'s advice), so a stalled loop stops
    the feeding and systemd restarts the service after WatchdogSec."""

    def __init__(self, notifier: SystemdNotifier):
        self.notifier = notifier
        self.period_s = notifier.watchdog_s / 2.0 if notifier.watchdog_s else None
        self._next_s = None
        self.fed = 0

    def feed(self, now_s: float) -> None:
        if self.period_s is None:
            return
        if self._next_s is None or now_s >= self._next_s:
            self._next_s = now_s + self.period_s
            if self.notifier.watchdog():
                self.fed += 1
