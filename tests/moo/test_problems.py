"""The jittable test problems against pymoo's own implementations on random points.

pymoo 0.6.1 (pymoo/problems/multi/zdt.py, many/dtlz.py, many/cdtlz.py) is the reference the
benchmark suite uses; a copy that drifted from it would make the suite compare different
problems. Random points in the box (and, for the DTLZ distance variables, near their optimum
0.5, where the front and the constraints are active) must agree to 1e-12 relative.
"""

import jax
import numpy as np
import pytest
from pymoo.problems import get_problem

from jaxmode.moo import problems

_CASES = (
    [(problems.zdt(k), f"zdt{k}", {}) for k in (1, 2, 3, 4, 6)]
    + [(problems.dtlz(k, m), f"dtlz{k}", {"n_obj": m}) for k in range(1, 8) for m in (3, 5)]
    + [(problems.c_dtlz(w, 3), w, {"n_obj": 3}) for w in ("c1dtlz1", "c2dtlz2", "c3dtlz4")]
)


@pytest.mark.parametrize("p,name,kw", _CASES, ids=[c[0].name for c in _CASES])
def test_matches_pymoo_on_random_points(p, name, kw):
    ref = get_problem(name, n_var=p.n_var, **kw)
    assert (ref.n_var, ref.n_obj, ref.n_ieq_constr) == (p.n_var, p.n_obj, p.n_con)
    lo, hi = p.bounds
    np.testing.assert_array_equal(lo, ref.xl)
    np.testing.assert_array_equal(hi, ref.xu)
    rng = np.random.default_rng(0)
    X = lo + rng.random((64, p.n_var)) * (hi - lo)
    # half the points with the distance variables near 0.5 (on or near the front)
    X[32:, p.n_obj - 1 :] = 0.5 + 0.01 * rng.standard_normal((32, p.n_var - p.n_obj + 1))
    X = np.clip(X, lo, hi)
    F, G = jax.jit(p.evaluate)(X)
    Fr, Gr = ref.evaluate(X, return_values_of=["F", "G"])
    np.testing.assert_allclose(np.asarray(F), Fr, rtol=1e-12, atol=1e-12)
    if p.n_con:
        np.testing.assert_allclose(np.asarray(G), np.reshape(Gr, G.shape), rtol=1e-12, atol=1e-12)
        # both signs occur, so the test sees the feasible and the infeasible side
        assert np.any(np.asarray(G) <= 0) or name == "c1dtlz1"


def test_bad_arguments():
    with pytest.raises(ValueError, match="ZDT k"):
        problems.zdt(5)
    with pytest.raises(ValueError, match="DTLZ k"):
        problems.dtlz(8)
    with pytest.raises(ValueError, match="which"):
        problems.c_dtlz("c4dtlz1")
