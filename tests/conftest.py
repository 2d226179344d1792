import json
import sys
from pathlib import Path

import pytest

import afc_jax  # noqa: E402,F401  (enables float64 and the CPU hang workarounds, see afc_jax/__init__.py)

TESTS = Path(__file__).parent
ROOT = TESTS.parent
sys.path.insert(0, str(TESTS))


@pytest.fixture(scope="session")
def public_cases():
    return [json.loads(line) for line in (TESTS / "data" / "public.jsonl").read_text().splitlines() if line.strip()]


def key_ours(rep: dict) -> tuple:
    """(first kind, per object, second kind) of an afc_jax report."""
    return (rep["first_kind"]["holds"], tuple(rep["first_kind"]["per_object"]), rep["second_kind"]["holds"])


def key_ref(o: dict) -> tuple:
    """The same of an oracle answer or a reference record of public.jsonl."""
    return (o["first_kind"], tuple(o["per_object"]), o["second_kind"])
