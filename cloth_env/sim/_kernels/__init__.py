"""Private Numba kernels. Public code validates input and then calls these; each kernel has a
plain NumPy reference in ``tests/naive.py`` and is tested against it to 1e-12."""
