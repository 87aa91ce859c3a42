"""Pointwise small-matrix algebra on complex numbers held as (real, imaginary) array pairs.

The ν-gap and margin kernels evaluate the same 3×3 (in general p×m, p, m ≤ 4) formula at
every (candidate, perturbed plant, frequency) point: about a million points per generation.
Written with ``complex128`` arrays and ``[..., p, m]`` trailing axes, XLA's CPU backend turns
each tiny matrix product into a batched dot and each complex operation into scalar code; the
kernel then runs at well under 1 GFLOP/s. Written here instead as nested Python lists of
real arrays — one array per matrix entry, real and imaginary parts apart — every operation
is an elementwise loop over the leading axes that XLA fuses and vectorizes (measured 5–10×
faster on the UUV's 3×3 plants, see ``benchmarks/nugap.py``).

Graph factors (``L L* = I + G*G``) use modified Gram–Schmidt on ``[I; G]``, as accurate as
a Householder QR for any gain (forming ``I + G*G`` and factoring it was tried: it is no
faster here and loses the unit eigenvalues once ``σ̄(G)² ≳ 1/ε``). Square roots and
divisions appear as one ``rsqrt`` per pivot, which keeps the fused loops vectorized.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

Array = jax.Array


class Cx:
    """A complex number (or array of them) as a (real, imaginary) pair of real arrays.

    Only the operations the kernels need: ``+``, ``-``, ``*`` (by ``Cx`` or real), division
    by a real, conjugation and squared modulus. ``None`` is not accepted; use ``Cx(0.0, 0.0)``.
    """

    __slots__ = ("re", "im")

    def __init__(self, re, im):
        self.re, self.im = re, im

    def __add__(self, o):
        if isinstance(o, Cx):
            return Cx(self.re + o.re, self.im + o.im)
        return Cx(self.re + o, self.im)

    __radd__ = __add__

    def __sub__(self, o):
        if isinstance(o, Cx):
            return Cx(self.re - o.re, self.im - o.im)
        return Cx(self.re - o, self.im)

    def __rsub__(self, o):
        return Cx(o - self.re, -self.im)

    def __neg__(self):
        return Cx(-self.re, -self.im)

    def __mul__(self, o):
        if isinstance(o, Cx):
            return Cx(self.re * o.re - self.im * o.im, self.re * o.im + self.im * o.re)
        return Cx(self.re * o, self.im * o)

    __rmul__ = __mul__

    def __truediv__(self, o):  # by a real array only
        return Cx(self.re / o, self.im / o)

    def conj(self) -> Cx:
        return Cx(self.re, -self.im)

    def abs2(self):
        return self.re * self.re + self.im * self.im

    def to_complex(self) -> Array:
        re, im = jnp.broadcast_arrays(
            jnp.asarray(self.re, jnp.float64), jnp.asarray(self.im, jnp.float64)
        )
        return jax.lax.complex(re, im)


CxMat = list[list[Cx]]


def split(X: Array) -> CxMat:
    """``X [..., p, m]`` (complex or real) as a nested ``p × m`` list of :class:`Cx`."""
    X = jnp.asarray(X)
    re, im = jnp.real(X), jnp.imag(X)
    p, m = X.shape[-2:]
    return [[Cx(re[..., i, j], im[..., i, j]) for j in range(m)] for i in range(p)]


def join(E: CxMat) -> Array:
    """Inverse of :func:`split`: a complex ``[..., p, m]`` array."""
    rows = [jnp.stack([e.to_complex() for e in row], axis=-1) for row in E]
    return jnp.stack(rows, axis=-2)


def ctranspose(E: CxMat) -> CxMat:
    return [[E[i][j].conj() for i in range(len(E))] for j in range(len(E[0]))]


def _dot(terms: list[Cx]) -> Cx:
    s = terms[0]
    for t in terms[1:]:
        s = s + t
    return s


def graph_factor(G: CxMat) -> list[list[Cx | None]]:
    """Lower ``L`` with ``L L* = I + G* G`` (m × m) for ``G`` p × m, accurate for any gain.

    Modified Gram–Schmidt on the columns of the graph ``[I; G]`` (``L = R*`` of its QR
    factor). Forming ``I + G* G`` and factoring it by Cholesky loses the identity to
    rounding once ``σ̄(G)² ≳ 1/ε`` mixes
    directions (an integrator at ω → 0 gives ``|G| ~ 1/ω``); here every column keeps its
    unit entries explicitly and each pivot is ``≥ 1``. The identity block's structural zeros
    are skipped, and the norms use one ``rsqrt`` each (no division).
    """
    p, m = len(G), len(G[0])
    # columns of [I; G]: identity part as {row: entry} (sparse), then the G part
    top: list[dict[int, Cx]] = [{j: Cx(1.0, 0.0)} for j in range(m)]
    bot: list[list[Cx]] = [[G[i][j] for i in range(p)] for j in range(m)]
    Qt: list[dict[int, Cx]] = []
    Qb: list[list[Cx]] = []
    L: list[list[Cx | None]] = [[None] * m for _ in range(m)]
    for j in range(m):
        vt, vb = dict(top[j]), list(bot[j])
        for i in range(j):
            terms = [Qt[i][k].conj() * vt[k] for k in Qt[i] if k in vt]
            terms += [qk.conj() * vk for qk, vk in zip(Qb[i], vb, strict=True)]
            r = _dot(terms)
            for k, q in Qt[i].items():
                vt[k] = vt[k] - r * q if k in vt else -(r * q)
            vb = [vk - r * qk for vk, qk in zip(vb, Qb[i], strict=True)]
            L[j][i] = r.conj()
        n2 = sum(v.abs2() for v in vt.values()) + sum(v.abs2() for v in vb)
        inv = jax.lax.rsqrt(n2)
        L[j][j] = Cx(n2 * inv, jnp.zeros_like(n2))
        Qt.append({k: v * inv for k, v in vt.items()})
        Qb.append([v * inv for v in vb])
    return L


def forward(L: list[list[Cx | None]], X: CxMat) -> CxMat:
    """``L⁻¹ X`` by forward substitution (``L`` from :func:`graph_factor`)."""
    n, k = len(L), len(X[0])
    Z: CxMat = []
    for i in range(n):
        inv = 1.0 / L[i][i].re  # type: ignore[union-attr]
        row = []
        for c in range(k):
            t = X[i][c]
            for j in range(i):
                t = t - L[i][j] * Z[j][c]  # type: ignore[operator]
            row.append(t * inv)
        Z.append(row)
    return Z


def matmul_h(W: CxMat) -> CxMat:
    """``W W*`` (Hermitian)."""
    n, k = len(W), len(W[0])
    H: CxMat = [[Cx(0.0, 0.0)] * n for _ in range(n)]
    for i in range(n):
        for j in range(i, n):
            s = _dot([W[i][c] * W[j][c].conj() for c in range(k)])
            if i == j:
                s = Cx(s.re, jnp.zeros_like(s.re))
            H[i][j] = s
            H[j][i] = s.conj()
    return H


#: Chebyshev coefficients of ``y(x) = cos((2/3)·arccos(u))``, ``u = (x + 1)/2``, on
#: ``x ∈ [−1, 1]``, degree 19: the largest root ``cos(φ/3)`` of ``4y³ − 3y = cos φ`` as a
#: function of ``u = cos(φ/2)``. ``y(u)`` is analytic on ``[0, 1]`` (its nearest singularity is
#: at ``u = −1``, i.e. ``x = −3``), so the series converges like ``(3 + √8)^−k``; the last
#: coefficient is 2e-17 and the sum is within 3e-16 of ``y`` (tests/lti/test_pairs.py
#: recomputes the coefficients and the error with mpmath at 50 digits, from the Chebyshev
#: interpolant at 20 first-kind nodes).
_COS_THIRD = (
    0.7580911654351291,
    0.24933602102708852,
    -0.008021174548795317,
    0.000655646818891165,
    -6.89243563279823e-05,
    8.188877173129078e-06,
    -1.0466055460825932e-06,
    1.4043322846141953e-07,
    -1.9510326190769272e-08,
    2.782320375264605e-09,
    -4.049391221915354e-10,
    5.990386523100135e-11,
    -8.980957670146699e-12,
    1.3615450721699085e-12,
    -2.0837359673968565e-13,
    3.214935668831495e-14,
    -4.995215649512274e-15,
    7.809131264245582e-16,
    -1.226728299754753e-16,
    1.8898539567912564e-17,
)


def cos_third_of_arccos(c: Array) -> Array:
    """``cos(arccos(c)/3)`` for ``c ∈ [−1, 1]`` without ``arccos`` or ``cos`` (abs. error ≤ 3e-16).

    The trigonometric solution of a cubic needs this one value per point. XLA's CPU
    ``arccos`` and ``cos`` cost about 25 ns an element together (one core, 1.3 M elements), as
    much as the rest of the ν-gap's 3×3 algebra at that point; here it is one square root
    (``u = cos(φ/2) = √((1 + c)/2)``) and a Clenshaw sum of :data:`_COS_THIRD` (about 2 ns). The
    square root carries the same conditioning as ``arccos`` near ``c = −1``, where the cubic's
    two largest roots meet.
    """
    x = 2.0 * jnp.sqrt(0.5 * (1.0 + c)) - 1.0
    b1, b2 = jnp.zeros_like(x), jnp.zeros_like(x)
    for a in _COS_THIRD[:0:-1]:  # Clenshaw: b_k = a_k + 2x b_(k+1) − b_(k+2)
        b1, b2 = a + 2.0 * x * b1 - b2, b1
    return _COS_THIRD[0] + x * b1 - b2


def lam_max_herm(H: CxMat) -> Array:
    """Largest eigenvalue of a Hermitian ``H`` (n ≤ 3, closed form; real array).

    n = 3 uses the trigonometric solution of the characteristic cubic of ``H − qI``
    (O. K. Smith, "Eigenvalues of a symmetric 3 × 3 matrix", CACM 4(4), 1961), with
    ``cos(arccos(·)/3)`` by :func:`cos_third_of_arccos`.
    """
    n = len(H)
    if n == 1:
        return H[0][0].re
    if n == 2:
        a, d = H[0][0].re, H[1][1].re
        return 0.5 * (a + d) + jnp.sqrt(0.25 * (a - d) ** 2 + H[0][1].abs2())
    if n != 3:
        raise ValueError(f"lam_max_herm: size {n} > 3 has no closed form here")
    a, b, c = H[0][0].re, H[1][1].re, H[2][2].re
    q = (a + b + c) / 3.0
    ba, bb, bc = a - q, b - q, c - q
    x, y, z = H[0][1], H[0][2], H[1][2]
    ax, ay, az = x.abs2(), y.abs2(), z.abs2()
    r2 = (ba * ba + bb * bb + bc * bc + 2.0 * (ax + ay + az)) / 6.0
    xzy = x * z * y.conj()
    detb = ba * bb * bc + 2.0 * xzy.re - ba * az - bb * ay - bc * ax
    pos = r2 > 0.0
    r = jnp.sqrt(jnp.where(pos, r2, 1.0))
    cphi = jnp.clip(jnp.where(pos, detb / (2.0 * r * r * r), 1.0), -1.0, 1.0)
    return jnp.where(pos, q + 2.0 * r * cos_third_of_arccos(cphi), q)


def det(M: CxMat) -> Cx:
    """Determinant (n ≤ 3 by cofactors, larger by unpivoted elimination is NOT provided)."""
    n = len(M)
    if n == 1:
        return M[0][0]
    if n == 2:
        return M[0][0] * M[1][1] - M[0][1] * M[1][0]
    if n != 3:
        raise ValueError(f"det: size {n} > 3 is not unrolled")
    return (
        M[0][0] * (M[1][1] * M[2][2] - M[1][2] * M[2][1])
        - M[0][1] * (M[1][0] * M[2][2] - M[1][2] * M[2][0])
        + M[0][2] * (M[1][0] * M[2][1] - M[1][1] * M[2][0])
    )


def eye_plus_ah_b(A: CxMat, B: CxMat) -> CxMat:
    """``I + A* B`` for ``A, B`` p × m (m × m)."""
    p, m = len(A), len(A[0])
    out: CxMat = []
    for i in range(m):
        row = []
        for j in range(m):
            s = _dot([A[k][i].conj() * B[k][j] for k in range(p)])
            row.append(s + 1.0 if i == j else s)
        out.append(row)
    return out


def eye_plus_a_bh(A: CxMat, B: CxMat) -> CxMat:
    """``I + A B*`` for ``A, B`` p × m (p × p)."""
    p, m = len(A), len(A[0])
    out: CxMat = []
    for i in range(p):
        row = []
        for j in range(p):
            s = _dot([A[i][k] * B[j][k].conj() for k in range(m)])
            row.append(s + 1.0 if i == j else s)
        out.append(row)
    return out


def chordal_sq(G1: CxMat, G2: CxMat, L1=None) -> Array:
    """Squared chordal distance ``κ(G1, G2)²`` (Vinnicombe 2001, eq. 3.6), entries as pairs.

    ``κ = σ̄(L2⁻¹ (G2 − G1) L1⁻*)`` with ``L1 L1* = I + G1* G1``, ``L2 L2* = I + G2 G2*``.
    ``L1`` may be passed in (it depends on ``G1`` only, shared by many ``G2``).
    """
    p, m = len(G1), len(G1[0])
    if L1 is None:
        L1 = graph_factor(G1)  # I + G1* G1
    L2 = graph_factor(ctranspose(G2))  # I + G2 G2*
    D = [[G2[i][j] - G1[i][j] for j in range(m)] for i in range(p)]
    T = forward(L2, D)  # L2⁻¹ Δ, p × m
    W = forward(L1, ctranspose(T))  # L1⁻¹ T* = Y*, m × p
    H = matmul_h(W) if m <= p else matmul_h(ctranspose(W))
    return lam_max_herm(H)


def solve(A: CxMat, B: CxMat) -> CxMat:
    """``A⁻¹ B`` for a small square ``A`` (n ≤ 4), unrolled Gaussian elimination.

    Partial pivoting by conditional row swaps (``jnp.where`` on every entry, so the batch
    never branches); an exactly singular ``A`` gives non-finite entries (masked by callers).
    """
    n, k = len(A), len(B[0])
    if n > 4:
        raise ValueError(f"solve: size {n} > 4 is not unrolled")
    R = [list(A[i]) + list(B[i]) for i in range(n)]  # augmented rows

    def pick(c, x, y):
        return Cx(jnp.where(c, x.re, y.re), jnp.where(c, x.im, y.im))

    for c in range(n):
        for i in range(c + 1, n):  # bring the largest |entry| of column c to row c
            sw = R[i][c].abs2() > R[c][c].abs2()
            R[c], R[i] = (
                [pick(sw, x, y) for x, y in zip(R[i], R[c], strict=True)],
                [pick(sw, y, x) for x, y in zip(R[i], R[c], strict=True)],
            )
        piv = R[c][c]
        inv = piv.conj() / piv.abs2()
        R[c] = [x * inv for x in R[c]]
        for i in range(n):
            if i != c:
                f = R[i][c]
                R[i] = [x - f * y for x, y in zip(R[i], R[c], strict=True)]
    return [row[n : n + k] for row in R]


__all__ = [
    "Cx",
    "chordal_sq",
    "cos_third_of_arccos",
    "ctranspose",
    "det",
    "eye_plus_a_bh",
    "eye_plus_ah_b",
    "forward",
    "graph_factor",
    "join",
    "lam_max_herm",
    "matmul_h",
    "solve",
    "split",
]
