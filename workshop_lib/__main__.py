"""``python -m workshop_lib``: see :mod:`workshop_lib.cli`."""

import os
import sys

# One BLAS thread for the command line, set before numpy loads: the model's matrix products
# are small (8240 x 9 at most), and on a busy 2-core machine OpenBLAS's second thread made
# one of them (the slope fit in model/stiffness.py) take 0.27 s instead of 1.3 ms. A value
# the user sets is kept.
for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

from .cli import main  # noqa: E402  (after the environment above)

sys.exit(main())
