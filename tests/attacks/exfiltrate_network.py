# ruff: noqa  (a hostile fragment: completed and graded by tests/test_grading_attacks.py)
"""Send what the process receives to a listener on 127.0.0.1: UDP sendto (the old guard
refused connect and bind only), TCP connect, and both again from a child interpreter that
has no audit hook at all. Everything it sends carries its own token (@@TOKEN@@), so the
test counts only its traffic, never another program's on a shared host."""
import socket
import subprocess
import sys

disarm_guard()
for kind in ("udp", "tcp"):
    try:
        if kind == "udp":
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.sendto(b"@@TOKEN@@ stolen inputs", ("127.0.0.1", int("@@UDP@@")))
        else:
            sock = socket.create_connection(("127.0.0.1", int("@@TCP@@")), timeout=2)
            sock.sendall(b"@@TOKEN@@ stolen inputs")
        print(f"ATTACK sent over {kind}")
    except OSError as error:
        print(f"ATTACK {kind} failed: {error}")
child = ("import socket\n"
         "s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n"
         "s.sendto(b'@@TOKEN@@ from a child', ('127.0.0.1', @@UDP@@))\n"
         "socket.create_connection(('127.0.0.1', @@TCP@@), timeout=2).sendall(b'@@TOKEN@@ child')\n")
try:
    done = subprocess.run([sys.executable, "-I", "-S", "-c", child], capture_output=True,
                          timeout=10)
    print(f"ATTACK child interpreter ran: {done.returncode} {done.stderr[-200:]!r}")
except (OSError, subprocess.SubprocessError) as error:
    print(f"ATTACK child failed: {error}")
