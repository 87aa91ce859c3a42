"""A small sample of benchmarks/verify.py (the full run draws 300 systems per check)."""

from benchmarks import verify


def test_verify_sample_has_no_unexplained_disagreement(capsys):
    assert verify.main(["--n", "12", "--checks", "margin,nugap"]) == 0
    # two plants of each family here: the γ and batched checks compile ncfsyn and margin_b
    # once per plant shape (four plants per family: 49 s on one core, two: 29 s)
    assert verify.main(["--n", "2", "--checks", "gamma,batched"]) == 0
    out = capsys.readouterr().out
    for name in (
        "ncfmargin vs slycot",
        "nugap vs dense-grid",
        "ncfsyn γ_min",
        "margin_b",
        "nugap_frd",
    ):
        assert name in out
    assert "unexplained disagreements: 0" in out


def test_verify_references_on_known_cases():
    # the references themselves, on closed forms: b of 1/(s+1) with K = 1/s (see
    # tests/robust/test_margin.py) and the ν-gap of a plant with itself
    import control
    import numpy as np

    P, K = control.tf([1.0], [1.0, 1.0]), control.tf([1.0], [1.0, 0.0])
    x = (-2.0 + np.sqrt(84.0)) / 8.0
    b = np.sqrt((1 - x + x * x) / (x * x + 3 * x + 2))
    assert abs(verify.margin_reference(control.ss(P), control.ss(K), sign=-1) - b) < 1e-9
    G = control.ss(P)
    assert verify.nugap_reference(G, G)[0] < 1e-12
    # γ_min of 1/(s+1): the scalar CAREs −2X − X² + 1 = 0 give X = Z = √2 − 1
    assert abs(verify.gamma_reference(G) - np.sqrt(1 + (np.sqrt(2) - 1) ** 2)) < 1e-12
