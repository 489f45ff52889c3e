"""examples/quickstart.ipynb runs top to bottom headless (nbclient + ipykernel, CPU)."""

import os

import nbformat
from nbclient import NotebookClient

NOTEBOOK = os.path.join(os.path.dirname(os.path.dirname(__file__)), "examples", "quickstart.ipynb")


def test_quickstart_notebook_executes(tmp_path):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}})
    client.execute()  # raises CellExecutionError naming the failing cell
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    html = [o["data"]["text/html"] for o in outputs if "text/html" in o.get("data", {})]
    assert any("<iframe srcdoc=" in h and "MeshCat.Viewer" in h for h in html), "inline replay"
    assert sum("image/png" in o.get("data", {}) for o in outputs) == 2, "joint and orientation plots"
    for name in ("joints.png", "orientation.png", "replay.html"):
        assert (tmp_path / name).stat().st_size > 10_000, name
