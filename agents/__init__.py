"""Training, evaluation and baseline policies for cloth-env (Stable-Baselines3 PPO)."""

import os

# Parallelism comes from one env per process (SubprocVecEnv); Numba's threads inside each env would
# oversubscribe the cores: measured 4.9 ms vs 401 ms per 16×16 control step on a loaded 2-core machine.
# Set before Numba is imported; vec-env workers inherit it. An explicit user setting wins.
os.environ.setdefault("NUMBA_NUM_THREADS", "1")
