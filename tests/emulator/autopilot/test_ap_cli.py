"""`fp-emulator serve` command line: bad arguments and busy ports exit 2 with one line;
--duration ends cleanly with status lines."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

from ap_helpers import free_tcp_ports, free_udp_ports

ROOT = Path(__file__).resolve().parents[3]


def _serve(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "emulator.cli", "serve", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=30)


def test_bad_arguments_exit_2_with_one_line():
    for args in (["--vehicles", "0"], ["--speedup", "-1"], ["--duration", "0"],
                 ["--base-port", "65535", "--vehicles", "3"]):
        r = _serve(*args)
        assert r.returncode == 2, args
        assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


def test_busy_port_exits_2():
    port = free_tcp_ports(1)
    with socket.socket() as s:
        s.bind(("127.0.0.1", port))
        s.listen(1)
        r = _serve("--flavor", "ardupilot", "--base-port", str(port), "--duration", "1")
    assert r.returncode == 2 and "cannot open port" in r.stderr


def test_duration_and_status_lines():
    r = _serve("--vehicles", "2", "--base-port", str(free_udp_ports(2)), "--duration", "1.5",
               "--speedup", "3", "--status-interval", "0.2")
    assert r.returncode == 0, r.stderr
    assert "sys2 AUTO.LOITER" in r.stdout and "dropped=0" in r.stdout
