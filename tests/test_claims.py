"""course.claims: what a notebook records is what the tests read back."""

import nbformat
import pytest

from course import claims


def _run(code: str):
    """Execute ``code`` in a real kernel (as a notebook) and return the executed notebook."""
    from nbclient import NotebookClient

    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(c) for c in code.split("\n# --\n")])
    NotebookClient(nb, timeout=60, kernel_name="python3").execute()
    return nb


def test_recorded_values_are_read_back_and_shown():
    nb = _run('import numpy as np\nfrom course.claims import claim\nr = claim("rate", np.float64(0.96871), "rate {value:.3f}")'
              '\n# --\nclaim("orders", np.array([1.0, 2.0]))\nclaim("ok", np.bool_(True))\nclaim("gap", float("nan"))')
    got = claims.claims_of(nb)
    assert got["rate"] == 0.96871 and got["orders"] == [1.0, 2.0] and got["ok"] is True
    assert got["gap"] != got["gap"]  # NaN survives the JSON round trip
    shown = nb.cells[0].outputs[0]["data"]["text/markdown"]
    assert shown == "rate 0.969"


def test_a_claim_made_twice_is_an_error():
    nb = _run('from course.claims import claim\nclaim("a", 1)\nclaim("a", 2)')
    with pytest.raises(ValueError, match="twice"):
        claims.claims_of(nb)


@pytest.mark.parametrize("name, value", [("not an id", 1), ("x", object())])
def test_bad_claims_are_refused(name, value):
    with pytest.raises((ValueError, TypeError)):
        claims.claim(name, value)
