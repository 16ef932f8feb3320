"""Where things are, for the tests and their helpers: the checkout, tests/ and this folder."""

from pathlib import Path

HELPERS = Path(__file__).resolve().parent
TESTS = HELPERS.parent
REPO_ROOT = TESTS.parent
