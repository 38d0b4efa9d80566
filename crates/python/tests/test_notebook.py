"""The example notebook (examples/armctl.ipynb) executes headless without an error. CI sets
ARMCTL_REQUIRE_NOTEBOOK=1 so that a missing nbclient fails instead of skipping."""

import os

import pytest

from conftest import ROOT


def test_example_notebook_runs():
    try:
        import nbclient
        import nbformat
    except ImportError:
        if os.environ.get("ARMCTL_REQUIRE_NOTEBOOK"):
            raise
        pytest.skip("nbclient is not installed")
    path = ROOT / "examples" / "armctl.ipynb"
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}})
    client.execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "CERTIFIED" in text and "certified r1" in text
