"""The compiled hybrid engine: stance dynamics, laws, DOP853 with event location, impact, batches.

Every function here is a module-level numba kernel over a float64 parameter array (layout.py
names its slots), compiled with ``cache=True``. With ``NUMBA_DISABLE_JIT=1`` the very same source
runs as plain Python (the test reference). The typed Python API (walker_sim.hybrid,
walker_analysis.limit_cycle, walker_control.laws) wraps these kernels.
"""
