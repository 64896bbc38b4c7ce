"""Eigen-decomposition of a small symmetric matrix by cyclic Jacobi rotations, without allocation.

The ICL estimators (Allen, Stubbs & Dixon eqs. 21-22, 17-18) need, at every change of a history stack, the
eigenvalues of the p x p stack sum ``G = sum Y_i^T Y_i`` (its minimum is the learning switch's test) and a
decomposition for their exact exponential update; p = 5. numpy's ``eigh`` allocates, which a kernel may
not (smartgym._jit), and for p = 5 a Jacobi sweep is cheap and accurate to a few ulps of ``||G||``
(Golub & Van Loan, Matrix Computations, 4th ed., Alg. 8.5.3, cyclic Jacobi).

Matrices are flat row-major slices ``a[o + i*n + j]`` of a larger array, so that they can live inside a
controller's discrete state.
"""

from __future__ import annotations

import math

from smartgym._jit import kernel

MAX_SWEEPS = 30


@kernel
def jacobi_eigen(a, oa, n, w, ow, v, ov):
    """Eigenvalues ``w[ow:ow+n]`` (ascending) and eigenvectors (columns of ``v[ov:]``, row-major n x n) of
    the symmetric matrix ``a[oa:]``, which is overwritten. Returns the number of sweeps used."""
    return _jacobi(a, oa, n, w, ow, v, ov)


@kernel
def jacobi_eigen5(a, oa, w, ow, v, ov):
    """:func:`jacobi_eigen` for n = 5 (the ICL estimators' p), the size a constant of the compiled code: its
    rotations' loops are unrolled and run side by side, with the same operations in the same order, so the
    same bits (measured: 1.45-1.5x faster on a 5 x 5 Gram matrix of 500 rows, interleaved in one run, load 1)."""
    return _jacobi(a, oa, 5, w, ow, v, ov)


@kernel(inline=True)
def _jacobi(a, oa, n, w, ow, v, ov):
    """The cyclic Jacobi method of :func:`jacobi_eigen` (inlined, so that a constant n is seen as one)."""
    for i in range(n):
        for j in range(n):
            v[ov + i * n + j] = 1.0 if i == j else 0.0
    sweeps = 0
    for sweep in range(MAX_SWEEPS):
        off = 0.0
        diag = 0.0
        for i in range(n):
            diag += a[oa + i * n + i] ** 2
            for j in range(i + 1, n):
                off += a[oa + i * n + j] ** 2
        sweeps = sweep
        # converged when the off-diagonal part is below rounding of the diagonal
        if off <= 1e-32 * diag or off == 0.0:
            break
        for p in range(n - 1):
            for r in range(p + 1, n):
                apr = a[oa + p * n + r]
                if apr == 0.0:
                    continue
                app = a[oa + p * n + p]
                arr = a[oa + r * n + r]
                # the rotation that zeroes a[p, r] (Golub & Van Loan Alg. 8.5.2, sym.schur2)
                tau = (arr - app) / (2.0 * apr)
                if tau >= 0.0:
                    t = 1.0 / (tau + math.sqrt(1.0 + tau * tau))
                else:
                    t = -1.0 / (-tau + math.sqrt(1.0 + tau * tau))
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = t * c
                for k in range(n):
                    akp = a[oa + k * n + p]
                    akr = a[oa + k * n + r]
                    a[oa + k * n + p] = c * akp - s * akr
                    a[oa + k * n + r] = s * akp + c * akr
                for k in range(n):
                    apk = a[oa + p * n + k]
                    ark = a[oa + r * n + k]
                    a[oa + p * n + k] = c * apk - s * ark
                    a[oa + r * n + k] = s * apk + c * ark
                for k in range(n):
                    vkp = v[ov + k * n + p]
                    vkr = v[ov + k * n + r]
                    v[ov + k * n + p] = c * vkp - s * vkr
                    v[ov + k * n + r] = s * vkp + c * vkr
    for i in range(n):
        w[ow + i] = a[oa + i * n + i]
    # insertion sort of the eigenpairs, ascending
    for i in range(1, n):
        j = i
        while j > 0 and w[ow + j - 1] > w[ow + j]:
            tmp = w[ow + j - 1]
            w[ow + j - 1] = w[ow + j]
            w[ow + j] = tmp
            for k in range(n):
                tmp = v[ov + k * n + j - 1]
                v[ov + k * n + j - 1] = v[ov + k * n + j]
                v[ov + k * n + j] = tmp
            j -= 1
    return sweeps
