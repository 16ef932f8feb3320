"""What an archive argument must be before it is read: an existing regular file or folder.

A device such as /dev/zero or a FIFO passes ``exists()`` and would be read for ever; it is
refused in one line by every command (run here, batches through flexcosim.runs.checks).
"""

from __future__ import annotations

from pathlib import Path


def archive_path_problem(path: Path) -> str | None:
    """Why ``path`` cannot be an .ssp archive, .ssd file or unpacked SSP folder, or None."""
    path = Path(path)
    if not path.exists():
        return f"{path}: no such file or folder"
    if not (path.is_file() or path.is_dir()):
        return (f"{path}: not a regular file or a folder (give an .ssp archive, an .ssd file or "
                "an unpacked SSP folder)")
    return None
