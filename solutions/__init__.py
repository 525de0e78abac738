"""Reference implementations of the five exercise functions (four graded, one optional), and
the one source of the student's ``workshop_lib/exercises.py`` (``python -m workshop_lib
stubs``), instructors only.

The student release leaves this package out.
"""
