"""The golden cases: co-simulations whose CSV output must stay bit-identical.

Each case is one ``flexcosim run`` of a built archive. ``record`` writes the SHA-256 of every
case's CSV (written at full precision, so equal hashes mean bit-identical results) together
with its last row, into ``tests/helpers/golden.json``; ``tests/fmus/test_golden.py`` re-runs them.
Refactorings must leave every hash unchanged; a change of results is a deliberate act:
re-record with ``python tests/helpers/golden_cases.py BUILD_DIR`` and say why in CHANGELOG.md.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

GOLDEN_FILE = Path(__file__).with_name("golden.json")
STOP_TIME = "10"

#: (case name, archive, extra `flexcosim run` options)
CASES: tuple[tuple[str, str, tuple[str, ...]], ...] = tuple(
    [(f"example{n}-{law}-{alg}", f"example{n}-{law}.ssp", ("--algorithm", alg))
     for n in (1, 2)
     for law in ("atsmc", "cf-atsmc", "astsmc", "ladrc")
     for alg in ("gauss-seidel", "jacobi")]
    + [("example1-pid-gauss-seidel", "example1-pid.ssp", ("--algorithm", "gauss-seidel")),
       ("example1-cf-atsmc-multirate", "example1-cf-atsmc.ssp",
        ("--algorithm", "jacobi", "--step", "0.0005", "--component-step", "controller=2",
         "--output-interval", "0.001"))]
)


def run_case(build: Path, archive: str, options: tuple[str, ...], out: Path) -> tuple[str, str]:
    """Run one case; return the SHA-256 of its CSV and its last line."""
    csv = out / (archive + ".csv")
    subprocess.run(
        [sys.executable, "-m", "flexcosim", "run", str(build / "ssp" / archive),
         "--stop-time", STOP_TIME, "--output", str(csv), *options],
        check=True, capture_output=True, text=True, cwd=Path(__file__).resolve().parents[2],
    )
    data = csv.read_bytes()
    return hashlib.sha256(data).hexdigest(), data.decode().rstrip("\n").rsplit("\n", 1)[-1]


def record(build: Path) -> dict[str, dict[str, str]]:
    """Run every case and write golden.json."""
    golden = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, archive, options in CASES:
            digest, last = run_case(build, archive, options, Path(tmp))
            golden[name] = {"sha256": digest, "last_row": last}
            print(name, digest)
    GOLDEN_FILE.write_text(json.dumps(golden, indent=1) + "\n")
    return golden


if __name__ == "__main__":
    record(Path(sys.argv[1] if len(sys.argv) > 1 else "build"))
