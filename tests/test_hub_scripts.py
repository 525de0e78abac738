"""The hub's own command lines read as an instructor reads them (issue 36, item 7)."""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "hub"))
pytest.importorskip("jupyterhub", reason="jupyterhub is not installed (pip install -r "
                                         "hub/requirements-hub.txt): the hub's scripts import it")

import warm_class  # noqa: E402 (hub/, beside the hub's config)


def test_the_warm_up_help_says_whole_sentences():
    description = warm_class.parser().description
    assert description.endswith("."), description
    assert "the class cache built" in description and "\n" not in description
