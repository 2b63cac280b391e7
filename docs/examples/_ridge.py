"""Polynomial ridge regression shared by the example scripts that map scene parameters to outcomes."""
import itertools

import numpy as np


def poly(x, degree):
    """Monomials of the columns of ``x`` up to ``degree``, a constant column first."""
    cols = [np.ones(len(x))]
    for k in range(1, degree + 1):
        cols += [np.prod(x[:, c], axis=1) for c in itertools.combinations_with_replacement(range(x.shape[1]), k)]
    return np.stack(cols, axis=1)


def fit(a, y, alpha):
    reg = alpha * np.eye(a.shape[1])
    reg[0, 0] = 0.0  # the intercept is not shrunk
    return np.linalg.solve(a.T @ a + reg, a.T @ y)
