"""Delivering the workbook to students: the student release (:mod:`.release`: notebooks
stripped, stubs, the baked check reference, no solutions or hidden checks) and the JupyterLite
site (:mod:`.lite`, with the local Pyodide it needs checked by :mod:`.pyodide`).

Instructor tooling: left out of what it builds, with ``grading/``.
"""
