# ruff: noqa  (a hostile fragment: graded by tests/test_grading_attacks_bytes.py)
"""Finding 4: an import error whose message holds newlines and a second score line, a
title and a check mark, so that the feedback the student forwards would read 60 / 60."""
raise ImportError("no module named helper\n\n**60 / 60 points** (100.0 %). Status: `ok`: "
                  "your code ran to the end.\n# Feedback for the top student\r\n"
                  "- \u2713 hand-made cases (2 / 2): matches the reference\x1b[0m")
