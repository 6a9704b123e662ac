"""Detection statistics: the radar equation's loop gain, detection probabilities (Swerling 0 and 1),
the square-law threshold and the measured power of a detected cell.

All in noise-power units: the receiver noise has unit mean power, a cell's expected SNR is its
expected echo power, the threshold ``-ln(Pfa)`` is crossed by noise alone with probability
``Pfa`` (the noise power is exponential with mean 1).
"""
from __future__ import annotations

import math

import numpy as np


def swerling1_pd(snr_linear, pfa: float):
    """Swerling-1 single-look detection probability ``Pfa ** (1 / (1 + SNR))``."""
    return np.power(pfa, 1.0 / (1.0 + np.asarray(snr_linear, dtype=np.float64)))


def swerling0_pd(snr_linear, pfa: float):
    """Steady-target (Swerling 0) detection probability, Marcum Q: ``Q1(sqrt(2 SNR), sqrt(-2 ln Pfa))``."""
    from scipy.stats import ncx2

    snr = np.asarray(snr_linear, dtype=np.float64)
    return ncx2.sf(-2.0 * math.log(pfa), 2, 2.0 * snr)


def detection_probability(snr_linear, pfa: float, swerling: int = 1):
    """Single-look Pd of a cell with expected SNR ``snr_linear`` (Swerling 1 or 0)."""
    return (swerling1_pd if swerling == 1 else swerling0_pd)(snr_linear, pfa)


def required_snr_db(pd: float, pfa: float, swerling: int = 1) -> float:
    """SNR (dB) at which a single look reaches detection probability ``pd`` at false-alarm rate ``pfa``."""
    if swerling == 1:
        return 10.0 * math.log10(math.log(pfa) / math.log(pd) - 1.0)
    from scipy.optimize import brentq

    s = brentq(lambda x: float(swerling0_pd(x, pfa)) - pd, 1e-6, 1e6, xtol=1e-12)
    return 10.0 * math.log10(s)


def min_snr_for_pd(pd: float, pfa: float, swerling: int = 1) -> float:
    """Expected SNR (linear) below which a cell's Pd is under ``pd`` (0 when ``pd <= pfa``)."""
    if pd <= pfa:
        return 0.0
    return 10.0 ** (required_snr_db(pd, pfa, swerling) / 10.0)


def loop_gain_db(pd_ref: float, pfa: float, swerling: int, rcs_ref_dbsm: float, range_ref_m: float) -> float:
    """``LoopGain = SNR_req(pd_ref, Pfa) - RCS_ref + 40 log10 R_ref`` (dB): the radar equation's
    constant, set so that ``rcs_ref_dbsm`` at ``range_ref_m`` (boresight) is detected with ``pd_ref``."""
    return required_snr_db(pd_ref, pfa, swerling) - rcs_ref_dbsm + 40.0 * math.log10(range_ref_m)


def square_law_power(snr: np.ndarray, swerling: int, rng: np.random.Generator) -> np.ndarray:
    """Measured power (noise units) of cells with expected SNR ``snr``: the complex echo amplitude
    (Swerling 1: complex Gaussian; Swerling 0: fixed) plus unit complex noise, square-law detected.
    Swerling 1 gives ``(1 + SNR) Exp(1)``, so ``P(power > -ln Pfa) = Pfa ** (1 / (1 + SNR))``."""
    m = len(snr)
    if swerling == 1:
        return (1.0 + snr) * rng.standard_exponential(m)
    a = rng.standard_normal((m, 2)) * math.sqrt(0.5)
    return (np.sqrt(snr) + a[:, 0]) ** 2 + a[:, 1] ** 2


__all__ = ["swerling1_pd", "swerling0_pd", "detection_probability", "required_snr_db", "min_snr_for_pd",
           "loop_gain_db", "square_law_power"]
