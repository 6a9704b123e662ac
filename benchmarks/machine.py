"""What every benchmark writes beside its figures: the machine it ran on."""
from __future__ import annotations

import os
import platform


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (the platform's processor string elsewhere)."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def load_average() -> float:
    """1-minute load average (NaN where the OS has none): other jobs inflate every figure."""
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
