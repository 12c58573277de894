"""What this machine has to give: host memory available, and sizes written
for people. Imports nothing of the package (the OBJ reader and the memory
estimate both ask it)."""

from __future__ import annotations

import os

GIB = 1 << 30


def gib(size: int) -> str:
    """A byte count in GiB, or MiB below a hundredth of one."""
    return f"{size / GIB:.2f} GiB" if size >= GIB / 100 else f"{size / (1 << 20):.1f} MiB"


def available_host_bytes() -> int | None:
    """Memory the OS can give without swapping (MemAvailable), else free
    pages; None where neither is known."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None
