"""The notebooks run headlessly from top to bottom (issue 10), so they never rot.

Each notebook is executed with nbclient in a kernel started from this interpreter (the
project's venv), through a kernel spec written into the test's temporary folder: nothing is
registered globally. The notebooks hold their own checks (``assert`` cells: fronts feasible,
Monte Carlo loops stable, μ bracket ordered, the column's textbook condition number); a
failing one raises here as ``CellExecutionError``. The stored files must stay stripped.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import nbformat
import pytest
from jupyter_client.kernelspec import KernelSpecManager
from jupyter_client.manager import KernelManager
from nbclient import NotebookClient

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
NAMES = ("01_uuv_pareto.ipynb", "02_your_plant.ipynb")


@pytest.mark.parametrize("name", NAMES)
def test_notebook_is_stripped(name):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code, f"{name} has no code cells"
    for c in code:
        assert c.outputs == [] and c.execution_count is None, f"{name}: outputs not stripped"


def _kernel_manager(tmp_path: Path) -> KernelManager:
    """A kernel manager that starts ``sys.executable -m ipykernel_launcher``."""
    spec_dir = tmp_path / "kernels" / "jaxmode-test"
    spec_dir.mkdir(parents=True)
    spec = {
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "jaxmode test kernel",
        "language": "python",
    }
    (spec_dir / "kernel.json").write_text(json.dumps(spec))
    ksm = KernelSpecManager(kernel_dirs=[str(tmp_path / "kernels")])
    return KernelManager(kernel_name="jaxmode-test", kernel_spec_manager=ksm)


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_notebook_executes(name, tmp_path):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    km = _kernel_manager(tmp_path)
    client = NotebookClient(
        nb,
        km=km,
        timeout=600,
        allow_errors=False,
        resources={"metadata": {"path": str(tmp_path)}},
    )
    try:
        # nbclient keeps a kernel it did not create alive unless told to clean it up
        client.execute(cleanup_kc=True)
    finally:
        if km.has_kernel:
            km.shutdown_kernel(now=True)
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    # every figure cell displayed its PNG
    images = [o for o in outputs if o.output_type == "display_data" and "image/png" in o.data]
    n_show = sum(c.source.count("show(") for c in nb.cells if c.cell_type == "code")
    assert len(images) >= n_show - 1  # minus the definition of show() itself
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "robstab:" in text and "% of the modeled uncertainty" in text
