"""respilot: teleoperation retargeting for multi-fingered robot hands (the ResPilot method)."""

import os
import sys

# respilot's linear algebra is tiny (16 joints, 24 calibration poses): multi-threaded BLAS only adds
# synchronisation, and on a busy 2-core machine OpenBLAS threads slowed a GP fit 45-fold (0.26 s -> 12 s).
# Default to one thread, unless the caller chose otherwise or imported numpy first.
if "numpy" not in sys.modules:
    for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_variable, "1")

__version__ = "0.1.0"
