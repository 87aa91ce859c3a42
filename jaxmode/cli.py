"""The ``jaxmode`` command line (typer)."""

from __future__ import annotations

import numpy as np
import typer

app = typer.Typer(
    help="jaxmode: H∞ loop shaping tuned by multiobjective differential evolution.",
    no_args_is_help=True,
    add_completion=False,
)


@app.callback()
def _root() -> None:
    """jaxmode: H∞ loop shaping tuned by multiobjective differential evolution."""


@app.command()
def info() -> None:
    """Print the embedded UUV model and the γ_min of the paper's five candidates."""
    import scipy.linalg as sl

    import jaxmode as jm
    from jaxmode import uuv

    P = uuv.nominal_plant()
    np.set_printoptions(precision=6, suppress=False, linewidth=110)
    typer.echo(f"UUV pitch model at {uuv.OPERATING_POINT}")
    typer.echo(f"states {uuv.STATE_NAMES}, inputs {uuv.INPUT_NAMES}, outputs {uuv.OUTPUT_NAMES}")
    typer.echo(f"A =\n{P.A}\nB =\n{P.B}\nC =\n{P.C}")
    typer.echo(f"open-loop poles: {np.linalg.eigvals(P.A)}")
    G = jm.as_ss(P)
    ws = jm.PaperWeights()
    typer.echo("\nγ_min of the shaped plant W2·P·W1 (scipy CAREs), paper Table IV RRNC beside it:")
    for name, th in zip(uuv.CANDIDATE_NAMES, uuv.paper_candidates(), strict=True):
        W1, W2 = ws(th)
        Gs = jm.series(jm.series(W1, G), W2)
        A, B, C = (np.asarray(M) for M in (Gs.A, Gs.B, Gs.C))
        X = sl.solve_continuous_are(A, B, C.T @ C, np.eye(B.shape[1]))
        Z = sl.solve_continuous_are(A.T, C.T, B @ B.T, np.eye(C.shape[0]))
        gmin = np.sqrt(1.0 + np.max(np.linalg.eigvals(X @ Z).real))
        typer.echo(f"  {name}: γ_min = {gmin:.4f}   (paper {uuv.TABLE_IV[name]['RRNC']:.4f})")


def main() -> None:  # pragma: no cover - console entry point
    app()
