"""How long the fast start's cache entries take to load: the system entry and the FMUs'
description entries of one archive (docs/cosimulation.md, "Caches"), in-process with a warm
file cache, median and minimum of 1000 loads; and the wall time of a second ``flexcosim run``
of 0.05 s (median of 5). Not a benchmark of run_benchmarks.py: a check of one change (the
entries' format), run before and after it on the same machine.

    PYTHONPATH=orchestrator python benchmarks/cache_load_timing.py build/ssp/native/example1-cf-atsmc.ssp
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main(archive: Path) -> None:
    os.environ["FLEXCOSIM_CACHE_DIR"] = tempfile.mkdtemp(prefix="cache-timing-")
    from flexcosim.master import fmu_description
    from flexcosim.master.fmu_instance import FmuCache, cached_extraction, content_digest
    from flexcosim.system.system_cache import _cached, _entry, read_archive

    system = read_archive(archive)
    fmus = [component.fmu for component in system.components.values()]
    for fmu in fmus:
        FmuCache().get(fmu)
    entry = _entry(archive)
    folders = [(cached_extraction(fmu), content_digest(fmu)) for fmu in fmus]

    def load() -> float:
        start = time.perf_counter()
        assert _cached(entry) is not None
        for folder, digest in folders:
            fmu_description.cached_description(folder, digest)
        return time.perf_counter() - start

    samples = [load() for _ in range(1000)]
    print(f"entries (system + {len(folders)} descriptions): median "
          f"{statistics.median(samples) * 1e3:.3f} ms, min {min(samples) * 1e3:.3f} ms")
    walls = []
    output = Path(os.environ["FLEXCOSIM_CACHE_DIR"]) / "out.csv"
    for _ in range(5):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "flexcosim", "run", str(archive), "--stop-time",
                        "0.05", "--output", str(output)], check=True, capture_output=True)
        walls.append(time.perf_counter() - start)
    print(f"second run: median {statistics.median(walls) * 1e3:.0f} ms, "
          f"min {min(walls) * 1e3:.0f} ms")


if __name__ == "__main__":
    main(Path(sys.argv[1]).resolve())
