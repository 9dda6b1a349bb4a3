"""What every compiled piece of mjforce shares: numba's decorator and cache (``kernel``), the
step vector's layout (``signals``), linear algebra that sums in one order on both paths
(``linalg``) and a run's memory as one vector (``arena``). Imports nothing else of mjforce."""
