"""Training, evaluation and baseline policies for cloth-env (Stable-Baselines3 PPO)."""

import os

# Parallelism comes from one env per process (SubprocVecEnv); Numba's threads inside each env would
# oversubscribe the cores: measured 4.9 ms vs 401 ms per 16×16 control step on a loaded 2-core machine.
# Set before Numba is imported; vec-env workers inherit it. An explicit user setting wins. Once Numba
# is imported (e.g. cloth_env came first) the setting is left alone: Numba re-reads it at every
# compile and refuses a value that differs from the one its threads started with.
import sys

if "numba" not in sys.modules:
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
