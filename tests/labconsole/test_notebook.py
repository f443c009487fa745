"""The example notebook (docs/notebooks/trial_in_python.ipynb) runs as written: the Python API
runs two real trials, the plots come out as images, the bank answers SQL, the report is written."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
NOTEBOOK = REPO / "docs" / "notebooks" / "trial_in_python.ipynb"


def test_the_example_notebook_runs_and_shows_its_plot_and_the_bank():
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            cell.outputs = []  # what is committed must not pass for what ran
    # The kernel runs in the repository root, so it imports this checkout.
    nbclient.NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(REPO)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    text = "".join(o.get("text", "") for o in outputs)
    assert any("image/png" in o.get("data", {}) for o in outputs), "the plot cell made no image"
    assert "success True" in text and "second trial:" in text, text
    assert "report.md" in text and "# Trial " in text, text
    assert not [o for o in outputs if o.get("output_type") == "error"]
