"""Randomized agreement of jaxmode's exact and batched functions with independent references.

    python -m benchmarks.verify [--n 300] [--seed 17] [--checks margin,nugap,gamma,batched]

Not part of ``make test`` (a small sample runs in tests/test_verify.py). Every check draws
``--n`` random plants with a fixed seed, cycling through six families: stable, a pole at 0,
a double integrator, a lightly damped mode (ζ = 0.01), unstable, and non-square (p ≠ m);
half of them have a feedthrough. The checks:

``margin``
    :func:`jaxmode.ncfmargin` against ``1/‖[I; K'](I − PK')⁻¹[I, P]‖∞`` with the loop closed
    by python-control's ``lft`` and normed by slycot's AB13DD (``control.linfnorm``). The
    controllers are LQG observers (scipy Riccati), a third of them with an integrator; one in
    eight is a random gain (often destabilizing: both must then say 0).
``nugap``
    :func:`jaxmode.nugap` against a dense-grid numpy computation: the chordal distance
    ``σ̄(Ñ2 M1 − M̃2 N1)`` from normalized coprime factors (scipy Riccati; finite at poles on
    the axis) on 20 001 frequencies including 0, and the winding number of
    ``det(N2* N1 + M2* M1)`` on the same grid (Vinnicombe 2001, Thm. 3.5). Documented
    exceptions: a pair whose ``min |det|`` on the grid is below 1e-7 (the winding test is
    decided by rounding there), and the grid's own resolution (the reference is a lower bound
    on the supremum: jaxmode may exceed it by up to 1e-3, never fall below it by more than 1e-6).
``gamma``
    :func:`jaxmode.ncfsyn`'s ``γ_min`` against ``sqrt(1 + λ_max(XZ))`` with ``X``, ``Z`` from
    ``scipy.linalg.solve_continuous_are`` (the D ≠ 0 normalized-LQG Riccati equations,
    Skogestad & Postlethwaite eqs. 9.66-9.67). Documented exception: a plant with reference
    ``γ_min > 1e4`` (``b ≤ 1e-4``) for which ``ncfsyn`` raises instead of answering (the
    Riccati solutions span more decades than float64 resolves; the solvers differ by up to
    2e-4 there).
``batched``
    the pipeline's kernels: :func:`jaxmode.margin_b` (vmapped, grid + golden section; the
    controllers as in ``margin``, integrators included) against
    :func:`jaxmode.ncfmargin`, and :func:`jaxmode.nugap_frd` (the ν-gap of frequency responses
    on a grid) against :func:`jaxmode.nugap`, on the same families (the batched ν-gap kernel
    indents the contour at s = 0 only: lightly damped pairs count, undamped ones are excluded,
    as documented in :func:`jaxmode.pole_counts`). Documented exceptions, both the grid's
    resolution: ``margin_b`` above the exact value (a missed peak) on a loop with a
    closed-loop damping ratio below 0.1 (its default grid has 10 points a decade), and
    ``nugap_frd`` on a plant with a damping ratio below 0.03 (400 points over 9 decades).
    ``margin_b`` is compared relative to ``max(b, 1e-4)``.

It prints, per check, the number of agreements and the worst disagreements.
"""

from __future__ import annotations

import argparse
import sys
import time

import control
import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg as sla

import jaxmode as jm

FAMILIES = ("stable", "pole_at_0", "double_integrator", "light_damping", "unstable", "nonsquare")


# --- random plants ----------------------------------------------------------------------------


def _stable_block(rng, n):
    """A random Hurwitz matrix (eigenvalues in [-3, -0.2], random basis)."""
    if n == 0:
        return np.zeros((0, 0))
    T = rng.standard_normal((n, n)) + 2 * np.eye(n)
    return T @ np.diag(-rng.uniform(0.2, 3.0, n)) @ np.linalg.inv(T)


def random_plant(rng, family: str) -> control.StateSpace:
    """One random plant of a family: 2-4 states, square 1-3 channels unless non-square."""
    n = int(rng.integers(2, 5))
    p = m = int(rng.integers(1, 3))
    if family == "nonsquare":
        p, m = [(1, 2), (2, 1), (3, 2), (2, 3)][int(rng.integers(0, 4))]
    if family == "pole_at_0":
        A = sla.block_diag(np.zeros((1, 1)), _stable_block(rng, n - 1))
    elif family == "double_integrator":
        A = sla.block_diag(np.array([[0.0, 1.0], [0.0, 0.0]]), _stable_block(rng, n - 2))
    elif family == "light_damping":
        w0 = rng.uniform(0.5, 5.0)
        A = sla.block_diag(
            np.array([[-0.01 * w0, w0], [-w0, -0.01 * w0]]), _stable_block(rng, n - 2)
        )
    elif family == "unstable":
        A = _stable_block(rng, n) + rng.uniform(0.5, 3.5) * np.eye(n)
    else:
        A = _stable_block(rng, n)
    T = rng.standard_normal((n, n)) + 2 * np.eye(n)  # hide the structure in a random basis
    A = T @ A @ np.linalg.inv(T)
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((p, n))
    D = rng.standard_normal((p, m)) * (rng.random() < 0.5)
    return control.ss(A, B, C, D)


def lqg_positive(P: control.StateSpace) -> control.StateSpace:
    """A stabilizing observer controller for ``u = K y`` (LQR + Kalman, scipy Riccati)."""
    A, B, C, D = (np.asarray(M) for M in (P.A, P.B, P.C, P.D))
    X = sla.solve_continuous_are(A, B, C.T @ C + 1e-2 * np.eye(A.shape[0]), np.eye(B.shape[1]))
    F = -B.T @ X
    Y = sla.solve_continuous_are(A.T, C.T, B @ B.T + 1e-2 * np.eye(A.shape[0]), np.eye(C.shape[0]))
    L = -Y @ C.T
    return control.ss(A + B @ F + L @ C + L @ D @ F, -L, F, np.zeros((B.shape[1], C.shape[0])))


def random_controller(rng, P: control.StateSpace) -> control.StateSpace:
    """Positive-feedback controller: LQG, LQG with an output integrator, or a random gain."""
    u = rng.random()
    if u < 1 / 8:
        return control.ss(
            np.zeros((0, 0)),
            np.zeros((0, P.noutputs)),
            np.zeros((P.ninputs, 0)),
            rng.standard_normal((P.ninputs, P.noutputs)),
        )
    if u < 0.45:
        m = P.ninputs
        integ = control.ss(np.zeros((m, m)), np.eye(m), np.eye(m), np.zeros((m, m)))
        try:
            K0 = lqg_positive(P * integ)  # design for P·(I/s): the loop of P with (I/s)·K0
            return integ * K0
        except np.linalg.LinAlgError:  # P·(I/s) not stabilizable (a zero of P at s = 0)
            pass
    return lqg_positive(P)


# --- references -------------------------------------------------------------------------------


def four_block(P, K, sign=1):
    """``[I; K'](I − PK')⁻¹[I, P]`` (``K' = sign K``), python-control ``lft`` of the open
    loop ``(d1, d2, u) → (y, u, y)``: one copy of each state, so integrators stay finite."""
    p, m, n = P.noutputs, P.ninputs, P.nstates
    A, B, C, D = P.A, P.B, P.C, P.D
    z = np.zeros
    G = control.ss(
        A,
        np.hstack([z((n, p)), B, B]),
        np.vstack([C, z((m, n)), C]),
        np.block([[np.eye(p), D, D], [z((m, p)), z((m, m)), np.eye(m)], [np.eye(p), D, D]]),
    )
    return G.lft(sign * K, nu=m, ny=p)


def margin_reference(P, K, sign=1) -> float:
    H = four_block(P, K, sign)
    if H.nstates and np.max(np.linalg.eigvals(H.A).real) >= -1e-9:
        return 0.0
    return 1.0 / float(control.linfnorm(H)[0])


def _graphs(P):
    """Normalized right ``[N; M]`` and left ``[Ñ, M̃]`` coprime factors (Zhou-Doyle-Glover
    Thm. 13.37 with D ≠ 0), realizations as tuples."""
    A, B, C, D = (np.asarray(M) for M in (P.A, P.B, P.C, P.D))
    p, m = D.shape
    R = np.eye(m) + D.T @ D
    X = sla.solve_continuous_are(A, B, C.T @ C, R, s=C.T @ D)
    F = -np.linalg.solve(R, D.T @ C + B.T @ X)
    Rm = np.linalg.inv(sla.sqrtm(R).real)
    right = (A + B @ F, B @ Rm, np.vstack([C + D @ F, F]), np.vstack([D @ Rm, Rm]))
    Rt = np.eye(p) + D @ D.T
    Z = sla.solve_continuous_are(A.T, C.T, B @ B.T, Rt, s=B @ D.T)
    H = -(Z @ C.T + B @ D.T) @ np.linalg.inv(Rt)
    Rtm = np.linalg.inv(sla.sqrtm(Rt).real)
    left = (A + H @ C, np.hstack([B + H @ D, H]), Rtm @ C, np.hstack([Rtm @ D, Rtm]))
    return right, left


def _fr(sys, w):
    A, B, C, D = sys
    n = A.shape[0]
    X = np.linalg.solve(
        1j * w[:, None, None] * np.eye(n) - A, np.broadcast_to(B, (w.size,) + B.shape)
    )
    return C @ X + D


NUGAP_GRID = np.concatenate([[0.0], np.logspace(-5, 5, 20000)])


def nugap_reference(P1, P2) -> tuple[float, float]:
    """(dense-grid ν-gap, min |det| on the grid) — see the module notes."""
    p = P1.noutputs
    (r1, _), (r2, l2) = _graphs(P1), _graphs(P2)
    G1, G2 = _fr(r1, NUGAP_GRID), _fr(r2, NUGAP_GRID)
    d = np.linalg.det(np.conj(np.swapaxes(G2, -1, -2)) @ G1)
    wno = np.sum(np.angle(d[1:] / d[:-1])) / np.pi  # ×2: the negative half mirrors it
    dmin = float(np.min(np.abs(d)))
    if dmin < 1e-12 or abs(wno) > 0.5:
        return 1.0, dmin
    L2 = _fr(l2, NUGAP_GRID)  # [Ñ2, M̃2]
    psi = L2[:, :, :-p] @ G1[:, p:, :] - L2[:, :, -p:] @ G1[:, :p, :]  # Ñ2 M1 − M̃2 N1
    return float(np.max(np.linalg.svd(psi, compute_uv=False)[:, 0])), dmin


def gamma_reference(P) -> float:
    """``sqrt(1 + λ_max(XZ))`` from scipy's CARE solutions (S&P eqs. 9.66-9.67)."""
    A, B, C, D = (np.asarray(M) for M in (P.A, P.B, P.C, P.D))
    S = np.eye(B.shape[1]) + D.T @ D
    R = np.eye(C.shape[0]) + D @ D.T
    X = sla.solve_continuous_are(A, B, C.T @ C, S, s=C.T @ D)
    Z = sla.solve_continuous_are(A.T, C.T, B @ B.T, R, s=B @ D.T)
    return float(np.sqrt(1.0 + np.max(np.linalg.eigvals(X @ Z).real)))


# --- checks -----------------------------------------------------------------------------------


class Tally:
    def __init__(self, name: str):
        self.name, self.ok, self.excused, self.bad, self.worst = name, 0, 0, [], []
        self.defects: list = []

    def add(self, family, err, tol, excuse=None, info="", defect=None):
        """``excuse``: a documented limit of the reference; ``defect``: a known bug of the
        function under test (counted and printed, never as an agreement)."""
        self.worst.append((err, family, info))
        if err <= tol:
            self.ok += 1
        elif excuse:
            self.excused += 1
        elif defect:
            self.defects.append((err, family, f"{info} [{defect}]"))
        else:
            self.bad.append((err, family, info))

    def report(self) -> str:
        n = self.ok + self.excused + len(self.bad) + len(self.defects)
        worst = sorted(self.worst, key=lambda t: -t[0])[:3]
        lines = [
            f"{self.name}: {self.ok}/{n} agree, {self.excused} documented exceptions, "
            f"{len(self.defects)} known defects, {len(self.bad)} unexplained"
        ]
        lines += [f"    KNOWN DEFECT {e:.2e} ({f}) {i}" for e, f, i in sorted(self.defects)[-2:]]
        lines += [f"    worst {e:.2e} ({f}) {i}" for e, f, i in worst]
        lines += [f"    UNEXPLAINED {e:.2e} ({f}) {i}" for e, f, i in sorted(self.bad)[-5:]]
        return "\n".join(lines)


def _plants(rng, n):
    """``n`` (family, plant) pairs, families in turn; a draw whose LQG design or coprime
    factors do not exist (scipy's CARE fails: not stabilizable/detectable) is drawn again."""
    out = []
    while len(out) < n:
        fam = FAMILIES[len(out) % len(FAMILIES)]
        P = random_plant(rng, fam)
        try:
            lqg_positive(P)
            _graphs(P)
        except np.linalg.LinAlgError:
            continue
        out.append((fam, P))
    return out


def check_margin(rng, n) -> Tally:
    t = Tally("ncfmargin vs slycot 1/‖four block‖∞")
    for fam, P in _plants(rng, n):
        K = random_controller(rng, P)
        ref = margin_reference(P, K)
        b, _ = jm.ncfmargin(P, K, sign=+1)
        b_neg, _ = jm.ncfmargin(P, -K)  # the same loop written for negative feedback
        err = max(abs(b - ref), abs(b_neg - ref)) / max(ref, 1e-12) if ref > 0 else max(b, b_neg)
        t.add(fam, err, 1e-6, info=f"b={b:.6g} ref={ref:.6g} K states {K.nstates}")
    return t


def check_nugap(rng, n) -> Tally:
    t = Tally("nugap vs dense-grid numpy (winding test)")
    for fam, P1 in _plants(rng, n):
        eps = 10.0 ** rng.uniform(-2, 0)
        A, B, C, D = (np.array(M) for M in (P1.A, P1.B, P1.C, P1.D))
        P2 = control.ss(
            A
            + eps * rng.standard_normal(A.shape) * (fam not in ("pole_at_0", "double_integrator")),
            B + eps * rng.standard_normal(B.shape),
            C + eps * rng.standard_normal(C.shape),
            D + eps * rng.standard_normal(D.shape) * (rng.random() < 0.5),
        )
        try:
            ref, dmin = nugap_reference(P1, P2)
        except np.linalg.LinAlgError:  # the perturbed plant lost stabilizability: skipped
            t.add(fam, np.inf, 1e-6, "no coprime factors for P2 (scipy CARE)", info="skipped")
            continue
        v, w_peak = jm.nugap(P1, P2)
        # the grid reference is a lower bound of the supremum: jaxmode may be up to 1e-3 above
        err = max(ref - v, (v - ref) - 1e-3 + 1e-6, 0.0)
        excuse = "winding decided by rounding" if dmin < 1e-7 else None
        # a double pole at 0 in a non-modal basis has eigenvalues ~1e-8 from 0 (its Jordan
        # block splits by √ε): until 2026-12-24 nugap sampled G(jω) among them and reported a
        # spurious peak at ω < 1e-6 on 17 of these 300 systems, counted as known defects. It
        # now treats them as the poles at 0 they stand for (_nugap._pole_classes), and any
        # disagreement is unexplained
        info = f"nugap={v:.6g} at ω={w_peak:.2g}, ref={ref:.6g} min|det|={dmin:.1e}"
        t.add(fam, err, 1e-6, excuse, info=info)
    return t


def check_gamma(rng, n) -> Tally:
    t = Tally("ncfsyn γ_min vs scipy Riccati")
    for fam, P in _plants(rng, n):
        ref = gamma_reference(P)
        try:
            _, _, info = jm.ncfsyn(P)
            g = info.gamma_min
        except (ValueError, RuntimeError) as exc:
            # γ_min > 1e4 (b < 1e-4): the Riccati solutions span more decades than float64
            # resolves; jaxmode declines (raises) instead of returning a number
            hopeless = ref > GAMMA_ILL_CONDITIONED
            t.add(
                fam,
                np.inf,
                1e-6,
                excuse=f"γ_min = {ref:.3g} > {GAMMA_ILL_CONDITIONED:g}: raised"
                if hopeless
                else None,
                info=f"raised {exc} (ref {ref:.6g})",
            )
            continue
        t.add(fam, abs(g - ref) / ref, 1e-6, info=f"γ_min={g:.8g} ref={ref:.8g}")
    return t


#: Beyond this γ_min (reference), ncfsyn may decline: the normalized coprime factor problem
#: is then so ill-conditioned that scipy's and jaxmode's γ_min differ by up to 2e-4.
GAMMA_ILL_CONDITIONED = 1e4
#: Below this plant damping ratio a ν-gap peak is narrower than nugap_frd's 400-point grid
#: (spacing 5.3 % in ω): frequency-response data cannot locate it better than the grid.
NUGAP_GRID_ZETA = 0.03

_margin_b_batch = jax.jit(jax.vmap(jm.margin_b))
#: Below this closed-loop damping ratio a resonance is narrower than margin_b's default grid
#: (10 points a decade, spacing 26 % in ω; a peak of damping ζ is ~2ζ wide) and may be missed.
MARGIN_GRID_ZETA = 0.1


def _min_damping(P) -> float:
    """Smallest damping ratio ``−Re λ / |λ|`` of the poles off the origin (1 if none)."""
    lam = np.linalg.eigvals(np.asarray(P.A))
    # off the origin: a double integrator's Jordan block, split by rounding into ±~1e-8 (often
    # ±j·1e-8, ζ ≈ 0), is no lightly damped mode
    lam = lam[np.abs(lam) > 1e-6]
    return float(np.min(-lam.real / np.abs(lam))) if lam.size else 1.0


def _pad_states(S: jm.SS, n: int) -> jm.SS:
    """``S`` with ``n − nstates`` extra states at s = −1 that neither input nor output sees:
    the transfer function and internal stability are unchanged, the shape is common."""
    k = n - S.nstates
    A = sla.block_diag(np.asarray(S.A), -np.eye(k))
    B = np.vstack([np.asarray(S.B), np.zeros((k, S.ninputs))])
    C = np.hstack([np.asarray(S.C), np.zeros((S.noutputs, k))])
    return jm.ss(A, B, C, np.asarray(S.D))


def check_batched(rng, n) -> tuple[Tally, Tally]:
    tb = Tally("margin_b (batched, grid) vs ncfmargin")
    tn = Tally("nugap_frd (batched, grid) vs nugap")
    w = jnp.logspace(-4, 5, 400)
    groups: dict = {}
    for fam, P in _plants(rng, n):
        K = random_controller(rng, P)  # a third with an integrator: the low-frequency hazard
        groups.setdefault((P.noutputs, P.ninputs), []).append((fam, P, K))
    for items in groups.values():
        # one compiled shape per I/O size: states padded with hidden stable modes
        nP = max(P.nstates for _, P, _ in items)
        nK = max(K.nstates for _, _, K in items)
        Ps = [_pad_states(jm.as_ss(P), nP) for _, P, _ in items]
        Ks = [_pad_states(jm.as_ss(K), nK) for _, _, K in items]
        stack = lambda ss: jm.SS(*(jnp.stack(M) for M in zip(*ss, strict=True)))  # noqa: E731
        b, _ = _margin_b_batch(stack(Ps), stack(Ks))
        for (fam, P, K), bb in zip(items, np.asarray(b), strict=True):
            ref, _ = jm.ncfmargin(P, K, sign=+1)
            # the grid (10 a decade) cannot see a closed-loop resonance narrower than its
            # spacing (documented in margin_b); a missed peak can only make b too LARGE
            zeta = _min_damping(control.feedback(P, K, sign=1))
            narrow = zeta < MARGIN_GRID_ZETA and bb >= ref * (1 - 1e-9)
            # relative to b, or absolute below b = 1e-4 (δν is never that small a number)
            tb.add(
                fam,
                abs(bb - ref) / max(ref, 1e-4),
                1e-5,
                excuse=f"closed-loop ζ = {zeta:.3g}: a peak narrower than the grid"
                if narrow
                else None,
                info=f"b={bb:.8g} exact={ref:.8g} ζ_cl={zeta:.3g}",
            )
    for fam, P1 in _plants(rng, n):
        A, B, C, D = (np.array(M) for M in (P1.A, P1.B, P1.C, P1.D))
        eps = 10.0 ** rng.uniform(-2, -0.5)
        P2 = control.ss(A, B + eps * rng.standard_normal(B.shape), C, D)
        exact, _ = jm.nugap(P1, P2)
        G1 = jm.freqresp(jm.as_ss(P1), w)
        G2 = jm.freqresp(jm.as_ss(P2), w)
        r = jm.nugap_frd(G1, G2, w, jm.pole_counts(P1), jm.pole_counts(P2))
        # a grid of 400 points and parabolic refinement: agreement to 1e-3 (benchmarks/nugap.py)
        zeta = min(_min_damping(P1), _min_damping(P2))
        tn.add(
            fam,
            abs(float(r.value) - exact),
            1e-3,
            excuse=f"plant ζ = {zeta:.3g}: a peak narrower than the grid"
            if zeta < NUGAP_GRID_ZETA
            else None,
            info=f"frd={float(r.value):.6g} exact={exact:.6g}",
        )
    return tb, tn


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=300, help="random systems per check")
    ap.add_argument("--seed", type=int, default=17)
    ap.add_argument("--checks", default="margin,nugap,gamma,batched")
    args = ap.parse_args(argv)
    tallies = []
    for name in args.checks.split(","):
        rng = np.random.default_rng([args.seed, FAMILIES.__len__(), len(name)])
        t0 = time.perf_counter()
        if name == "margin":
            out = [check_margin(rng, args.n)]
        elif name == "nugap":
            out = [check_nugap(rng, args.n)]
        elif name == "gamma":
            out = [check_gamma(rng, args.n)]
        elif name == "batched":
            out = list(check_batched(rng, args.n))
        else:
            raise SystemExit(f"--checks: unknown check {name!r}")
        for t in out:
            print(t.report() + f"   [{time.perf_counter() - t0:.0f} s]", flush=True)
        tallies += out
    bad = sum(len(t.bad) for t in tallies)
    print(f"known defects: {sum(len(t.defects) for t in tallies)}")
    print(f"unexplained disagreements: {bad}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
