"""Instructor tooling: grade a class of submissions, build the student release.

Left out of the student release (with solutions/ and tests/hidden/): see README, "For
instructors". Sub-commands: ``python -m workshop_lib grade`` and ``... release``.
"""
