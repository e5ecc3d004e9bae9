"""An independent fine-step RK4 integration of eq. (1)–(3), to check the tick integrator.

Vectorised over a batch of parameter sets (one row each), so that all corner cases are
integrated together in one pass.
"""

from __future__ import annotations

import numpy as np


def matsuoka_rk4(A, t_r, t_a, b, u, seconds, h=5e-4, x0=None, sample_dt=1 / 60):
    """y_0 − y_1 sampled every sample_dt, integrated with RK4 at step h; (batch, samples)."""
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    t_r, t_a, b = (np.atleast_1d(np.asarray(v, dtype=float))[:, None] for v in (t_r, t_a, b))
    batch = max(t_r.shape[0], t_a.shape[0], b.shape[0], np.atleast_1d(u).shape[0])
    u = np.broadcast_to(np.atleast_1d(np.asarray(u, dtype=float))[:, None], (batch, n))
    x = np.zeros((batch, n))
    if x0 is not None:
        x[:] = x0
    z = np.zeros((batch, n))

    def f(x, z):
        y = np.maximum(x, 0)
        return t_r * (-x - y @ A.T - b * z + u), t_a * (-z + y)

    every = round(sample_dt / h)
    out = []
    for i in range(round(seconds / h)):
        k1 = f(x, z)
        k2 = f(x + h / 2 * k1[0], z + h / 2 * k1[1])
        k3 = f(x + h / 2 * k2[0], z + h / 2 * k2[1])
        k4 = f(x + h * k3[0], z + h * k3[1])
        x = x + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        z = z + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        if (i + 1) % every == 0:
            y = np.maximum(x, 0)
            out.append(y[:, 0] - y[:, 1])
    return np.stack(out, axis=1)
