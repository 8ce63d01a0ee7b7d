"""Fixtures shared by the test modules."""
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

#: size of the small file system the disk-full tests fill [bytes]
TMPFS_SIZE = 2 * 1024 * 1024


@pytest.fixture
def tmpfs():
    """A 2 MiB tmpfs mounted for the test (a disk that really fills up); skipped where mounting is
    not allowed (it needs root, or a CI container with the capability)."""
    where = Path(tempfile.mkdtemp(prefix="prism-tmpfs-"))
    mount = shutil.which("mount")
    p = (subprocess.run([mount, "-t", "tmpfs", "-o", f"size={TMPFS_SIZE}", "tmpfs", str(where)],
                        capture_output=True, text=True) if mount else None)
    if p is None or p.returncode != 0:
        where.rmdir()
        pytest.skip(f"cannot mount a small tmpfs to fill ({p.stderr.strip() if p else 'no mount command'}): "
                    f"needs root")
    try:
        yield where
    finally:
        subprocess.run(["umount", str(where)], capture_output=True)
        where.rmdir()
