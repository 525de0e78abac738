"""Reference implementations of the four exercise functions (instructors only).

The student release leaves this package out.
"""
