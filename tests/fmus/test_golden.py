"""Golden outputs: the archives' results stay bit-identical across refactorings.

The cases and how to re-record them are in tests/helpers/golden_cases.py.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from golden_cases import CASES, GOLDEN_FILE, run_case

GOLDEN = json.loads(GOLDEN_FILE.read_text())


@pytest.mark.parametrize(("name", "archive", "options"), CASES, ids=[c[0] for c in CASES])
def test_bit_identical(built: Path, tmp_path: Path, name: str, archive: str,
                       options: tuple[str, ...]) -> None:
    digest, last = run_case(built, archive, options, tmp_path)
    expected = GOLDEN[name]
    assert last == expected["last_row"], f"{name}: last row changed"
    assert digest == expected["sha256"], f"{name}: output changed before the last row"
