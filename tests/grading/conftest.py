from __future__ import annotations

import json
from pathlib import Path

import pytest

SCHEMA = json.loads((Path(__file__).parent / "gradescope_results.schema.json").read_text())


@pytest.fixture(scope="session")
def valid_results():
    """``valid_results(results)``: whether ``results`` is a result by Gradescope's autograder
    specification (gradescope_results.schema.json, written from the specification)."""
    import jsonschema

    validator = jsonschema.Draft202012Validator(SCHEMA)
    return validator.is_valid
