"""Contact-quality statistics as EN 50318 / EN 50367 practice computes them.

Method: the contact force is low-pass filtered at 20 Hz with a zero-phase
filter (4th-order Butterworth run forwards and backwards, scipy's
sosfiltfilt) over the whole record, then evaluated over the analysed window
of positions only (by default the two middle spans, so the fixed line ends
do not count). Fm and sigma are the mean and standard deviation of the
filtered force; statistical max/min are Fm +/- 3 sigma; actual max/min are the
extremes of the filtered force; contact loss is the share of samples with no
contact (raw force <= 0), in percent of time. Uplift statistics are over the
contact-wire uplift at the contact point (raw), and the maximum support uplift
is the largest contact-wire uplift at a support inside the window, sampled at
the support nearest the pantograph.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.signal import butter, sosfiltfilt


@dataclass(frozen=True)
class ContactStatistics:
    fm_n: float
    sigma_n: float
    stat_max_n: float
    stat_min_n: float
    max_n: float
    min_n: float
    max_support_uplift_m: float
    contact_loss_pct: float
    uplift_mean_m: float
    uplift_sigma_m: float
    n_samples: int

    def to_dict(self) -> dict:
        return asdict(self)


def lowpass(signal: np.ndarray, sample_rate_hz: float, cutoff_hz: float = 20.0) -> np.ndarray:
    signal = np.asarray(signal, dtype=float)
    if cutoff_hz >= 0.5 * sample_rate_hz:
        return signal.copy()
    sos = butter(4, cutoff_hz, fs=sample_rate_hz, output="sos")
    return sosfiltfilt(sos, signal)


def contact_statistics(time_s, position_m, force_n, uplift_m, window_m, *, support_x_m=None,
                       support_uplift_m=None, cutoff_hz: float = 20.0) -> ContactStatistics:
    t = np.asarray(time_s, dtype=float)
    x = np.asarray(position_m, dtype=float)
    f = np.asarray(force_n, dtype=float)
    up = np.asarray(uplift_m, dtype=float)
    if not (len(t) == len(x) == len(f) == len(up)):
        raise ValueError("time, position, force and uplift must have the same length")
    if len(t) < 16:
        raise ValueError("too few samples for statistics")
    dt = float(np.median(np.diff(t)))
    if dt <= 0:
        raise ValueError("time must increase")
    filtered = lowpass(f, 1.0 / dt, cutoff_hz)
    x0, x1 = window_m
    inside = (x >= x0) & (x <= x1)
    if inside.sum() < 16:
        raise ValueError(f"too few samples inside the analysed window {x0:g}-{x1:g} m")
    fw = filtered[inside]
    fm, sigma = float(fw.mean()), float(fw.std())
    max_support = float("nan")
    if support_x_m is not None and support_uplift_m is not None:
        sx = np.asarray(support_x_m, dtype=float)
        su = np.asarray(support_uplift_m, dtype=float)
        at_window_supports = (sx >= x0 - 1e-9) & (sx <= x1 + 1e-9)
        if at_window_supports.any():
            max_support = float(su[at_window_supports].max())
    return ContactStatistics(
        fm_n=fm, sigma_n=sigma, stat_max_n=fm + 3.0 * sigma, stat_min_n=fm - 3.0 * sigma,
        max_n=float(fw.max()), min_n=float(fw.min()), max_support_uplift_m=max_support,
        contact_loss_pct=float(100.0 * np.mean(f[inside] <= 0.0)),
        uplift_mean_m=float(up[inside].mean()), uplift_sigma_m=float(up[inside].std()),
        n_samples=int(inside.sum()),
    )
