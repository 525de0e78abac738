"""Instructor tooling: grade a class of submissions (the release is :mod:`workshop_lib.delivery`).

Left out of the student release (with solutions/ and tests/hidden/): see README, "For
instructors". Sub-commands: ``python -m workshop_lib grade`` and ``... collect``.
"""
