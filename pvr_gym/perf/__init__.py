"""Performance: the throughput benchmark, the accelerator doctor, OpenMP's wait policy.

Kept free of imports: :mod:`pvr_gym` imports :mod:`~pvr_gym.perf.omp` before anything loads torch."""
