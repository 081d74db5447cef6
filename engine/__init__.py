"""The DEM engine: pure numerics for the seed paper's column collapse.

It imports no web, queue or storage code, so a plain script can build a scene, run it and
read the particles (engine.column, engine.simulation); see docs/architecture.md.
"""

from .numba_startup import answer_the_blas_check_without_importing_scipy, leave_out_numbas_cffi_support
from .numba_target import choose_cpu_model

choose_cpu_model()
answer_the_blas_check_without_importing_scipy()
leave_out_numbas_cffi_support()
