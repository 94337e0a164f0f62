"""What a read of an input file would cost in memory, checked before a byte is read.

A scan file is parsed into float64 arrays, copied and fitted: its size bounds the memory the command
will take. A file that would take more than this process may have (the system's available memory, a
cgroup's limit, ``ulimit -v``) is refused by name, exit 3, instead of dying of ``MemoryError`` minutes in;
a file that is mostly holes (sparse) is refused at once, since no scanner writes one.
"""

from __future__ import annotations

import os
import resource
from pathlib import Path

#: Memory a read takes per byte of file, parsed: a text cloud's rows become float64 arrays, copies and
#: the fit's working set (a 2 GB text file took 18.9 GB; a 73 MB, 3M-point scan peaked at 1.1 GB: 15×).
READ_MEMORY_PER_FILE_BYTE = 16
#: A regular file with less than this share of its size allocated on disk is mostly holes (a sparse
#: file reads as zeros): no scanner writes one.
SPARSE_ALLOCATED_SHARE = 0.05
#: Files smaller than this are read whatever the figures above say (a filesystem may not report blocks).
_SMALL_FILE_BYTES = 64 * 1024**2


def available_memory_bytes() -> int | None:
    """Memory this process may still take: the least of the system's available memory, the cgroup's
    limit less its use, and the address-space limit (``ulimit -v``) less what is mapped; None if unknown."""
    bounds = []
    try:
        with open("/proc/meminfo", encoding="ascii") as handle:
            fields = dict(line.split(":", 1) for line in handle if ":" in line)
        bounds.append(int(fields["MemAvailable"].split()[0]) * 1024)
    except (OSError, KeyError, ValueError):
        pass
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if limit != "max":
            bounds.append(int(limit) - int(Path("/sys/fs/cgroup/memory.current").read_text()))
    except (OSError, ValueError):
        pass
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        try:
            mapped = int(Path("/proc/self/statm").read_text().split()[0]) * os.sysconf("SC_PAGE_SIZE")
        except (OSError, ValueError, IndexError):
            mapped = 0
        bounds.append(soft - mapped)
    return min(bounds) if bounds else None


def unaffordable_read_because(status: os.stat_result, what: str) -> str | None:
    """Why a file of this ``os.stat`` should not be read (mostly holes, or more memory than this process
    has), in words after its name; None when it may be read."""
    size = status.st_size
    if size < _SMALL_FILE_BYTES:
        return None
    allocated = getattr(status, "st_blocks", None)
    if allocated is not None and allocated * 512 < SPARSE_ALLOCATED_SHARE * size:
        return (
            f"a sparse file ({size / 1024**3:.1f} GiB, {allocated * 512 / 1024**2:.0f} MiB on disk): "
            f"mostly holes, not a {what}"
        )
    available = available_memory_bytes()
    needed = size * READ_MEMORY_PER_FILE_BYTE
    if available is not None and needed > available:
        return (
            f"{size / 1024**3:.2f} GiB would take about {needed / 1024**3:.1f} GiB of memory to "
            f"read and fit, and {max(available, 0) / 1024**3:.1f} GiB are available: downsample or crop the "
            "scan first"
        )
    return None
