"""sd_notify over a real unix datagram socket given as NOTIFY_SOCKET (a path and an abstract name),
the watchdog period from WATCHDOG_USEC/WATCHDOG_PID, and the feeder's rate limit."""
import os
import socket

import pytest

from companion.service.notify import SystemdNotifier, WatchdogFeeder


@pytest.fixture(params=["path", "abstract"])
def notify_socket(request, tmp_path):
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    if request.param == "path":
        addr = str(tmp_path / "notify.sock")
        s.bind(addr)
    else:
        name = f"companion-test-{os.getpid()}-{id(s)}"
        s.bind("\0" + name)
        addr = "@" + name
    s.settimeout(2.0)
    yield s, addr
    s.close()


def received(sock):
    out = []
    sock.setblocking(False)
    try:
        while True:
            out.append(sock.recv(4096).decode())
    except BlockingIOError:
        pass
    sock.settimeout(2.0)
    return out


def test_ready_status_watchdog_stopping_arrive_as_datagrams(notify_socket):
    sock, addr = notify_socket
    n = SystemdNotifier({"NOTIFY_SOCKET": addr})
    assert n.enabled
    assert n.ready("standby") and n.status("active\nx") and n.watchdog() and n.stopping("done")
    assert received(sock) == ["READY=1\nSTATUS=standby", "STATUS=active x", "WATCHDOG=1",
                              "STOPPING=1\nSTATUS=done"]
    n.close()


def test_without_notify_socket_every_call_is_a_no_op():
    n = SystemdNotifier({})
    assert not n.enabled and n.watchdog_s is None
    assert not n.ready() and not n.watchdog()


def test_a_vanished_socket_is_counted_never_raised(tmp_path):
    n = SystemdNotifier({"NOTIFY_SOCKET": str(tmp_path / "gone.sock")})
    assert not n.watchdog() and n.errors == 1 and n.last_error


@pytest.mark.parametrize("env, period", [
    ({"WATCHDOG_USEC": "3000000"}, 3.0),
    ({"WATCHDOG_USEC": "3000000", "WATCHDOG_PID": str(os.getpid())}, 3.0),
    ({"WATCHDOG_USEC": "3000000", "WATCHDOG_PID": "1"}, None),       # another process's watchdog
    ({"WATCHDOG_USEC": "0"}, None), ({"WATCHDOG_USEC": "x"}, None), ({}, None)])
def test_watchdog_period_from_the_environment(env, period, tmp_path):
    n = SystemdNotifier({"NOTIFY_SOCKET": str(tmp_path / "s"), **env})
    assert n.watchdog_s == period


def test_feeder_sends_at_most_every_half_watchdog_period(notify_socket):
    sock, addr = notify_socket
    n = SystemdNotifier({"NOTIFY_SOCKET": addr, "WATCHDOG_USEC": "2000000"})
    f = WatchdogFeeder(n)
    assert f.period_s == 1.0
    for t in (0.0, 0.001, 0.5, 0.999, 1.0, 1.5, 2.0, 2.0005):   # loop ticks, s
        f.feed(t)
    assert received(sock) == ["WATCHDOG=1"] * 3 and f.fed == 3      # at 0, 1.0 and 2.0


def test_feeder_without_watchdog_sends_nothing(notify_socket):
    sock, addr = notify_socket
    f = WatchdogFeeder(SystemdNotifier({"NOTIFY_SOCKET": addr}))
    for t in range(10):
        f.feed(float(t))
    assert received(sock) == []
