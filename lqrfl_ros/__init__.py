"""
Fuzzy-tuned LQR (LQR-FL) control of a 2-DOF planar arm on ROS 2.

Importing the package makes OpenBLAS single-threaded, unless the user chose a thread count
(``OPENBLAS_NUM_THREADS`` or ``OMP_NUM_THREADS``). Every matrix here is at most 8 x 8, too
small for threads to share: OpenBLAS threads then only spin beside the caller, which in a
node suite takes processor time from the other nodes (doc/performance.md, "BLAS threads").
Set before numpy loads OpenBLAS, it holds for this process and every process it starts.
"""

import os

if not {'OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS'} & set(os.environ):
    os.environ['OPENBLAS_NUM_THREADS'] = '1'
