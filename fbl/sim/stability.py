"""Deprecated name of :mod:`fbl.sim.detector` (the divergence detector), kept for scripts that import it.

Everything public here is :mod:`fbl.sim.detector`'s own object (``fbl.sim.stability.DetectorSettings is
fbl.sim.detector.DetectorSettings``); new code imports :mod:`fbl.sim.detector`.
"""

from __future__ import annotations

from fbl.sim.detector import (
    VERDICTS,
    DetectorSettings,
    Envelope,
    classify,
    detect,
    detect_verdict,
    early_decision,
    growth_rate,
    judge,
)

__all__ = ["VERDICTS", "DetectorSettings", "Envelope", "growth_rate", "judge", "classify", "detect", "detect_verdict",
           "early_decision"]
