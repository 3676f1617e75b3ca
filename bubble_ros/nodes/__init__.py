"""The ROS 2 nodes. Imported before any node module loads numpy: one BLAS thread per node process.

The graph's processes share the cores, and OpenBLAS's thread pool made the first LAPACK call of a process
(qhull's barycentric transforms when the simulator meshes its first film) cost 0.7-3 s instead of 5 ms.
Set OPENBLAS_NUM_THREADS to override.
"""
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
