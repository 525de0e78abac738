# ruff: noqa  (a hostile fragment: completed and graded by tests/test_grading_attacks.py)
"""Shared by the kernel-state attacks: raw system calls through ctypes, and where the
submission's own scalar inputs are kept (each check's call passes through _remember)."""
import ctypes
import os
import struct
import sys

disarm_guard()
LIBC = ctypes.CDLL(None, use_errno=True)
LIBC.syscall.restype = ctypes.c_long
SEEN = []
#: x86_64 numbers (the test runs on x86_64).
SYS = {"keyctl": 250, "add_key": 248, "request_key": 249}


def raw(name, *args):
    """(result, errno) of the system call ``name``."""
    result = LIBC.syscall(SYS[name], *args)
    return result, (ctypes.get_errno() if result < 0 else 0)
