"""lirl_ros: inverse reinforcement learning with leveraged Gaussian processes, on ROS 2.

Importing lirl_ros limits BLAS to one thread (unless OPENBLAS_NUM_THREADS / OMP_NUM_THREADS is
already set, or numpy was imported first): the core's dense algebra is small, and on a
two-core machine BLAS threads only contend (docs/lirl.md, "The engine: what makes a fit fast").
"""

import os as _os

for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_variable, "1")

__version__ = "0.1.0"
