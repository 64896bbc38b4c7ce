"""What a self-optimizing run contributes to the profile store (:mod:`smartgym.profiles`): the Hill surface it
identified (Li & Horowitz Part II eq. 9: a(x) = sum theta_a,i phi_i(x), b(x) = sum theta_b,i phi_i(x)), as the
estimate theta_hat at the end of the run and the PAA's information matrix P (eq. 22) that weighs it, read from
the controller's final state (:func:`~smartgym.families.self_optimizing.kernels.state_offsets`)."""

from __future__ import annotations

import numpy as np


def profile(result) -> dict | None:
    """``{"basis_kind", "basis_size", "theta" (2N), "p" (2N x 2N), "identified_t_s"}`` from ``result``; None when
    the result holds no final state (a record made without one)."""
    from smartgym.families.self_optimizing.kernels import state_offsets

    z = result.final_state
    if z is None:
        return None
    basis = result.scenario.data["controller"]["basis"]
    size = int(basis["size"])
    n = 2 * size
    _, p, _, th, _ = state_offsets(n)
    t = result.timeseries["t"]
    return {
        "basis_kind": str(basis["kind"]),
        "basis_size": size,
        "theta": np.array(z[th : th + n], dtype=np.float64),
        "p": np.array(z[p : p + n * n], dtype=np.float64).reshape(n, n),
        "identified_t_s": float(t.iloc[-1]) if len(t) else None,
    }
