"""Diagnosis speed on mill data, and the spectral core against per-pair scipy.csd.

Run:  .venv/bin/python benchmarks/bench_diagnose.py [--hours H] [--repeat R]

Prints the wall time (best of R) of `estimate_pmr` with the time-domain estimator on 24 h
and 60 h of noisy data beside the spectral estimator on the same records (the baseline
measured in the same run), of `partial_correlation`, and of the
cross-spectral matrix of the 15 signals PMR uses (9 channel outputs, 3 CVs, 3 set-points)
by `cross_spectral_matrix` (one FFT pass) beside the baseline of one `scipy.signal.csd`
call per pair, with the ratio and the largest difference between the two.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
from scipy import signal

import mpmkit
from mpmkit.detection import (
    PMRSettings,
    cross_spectral_matrix,
    estimate_pmr,
    partial_correlation,
)

SPECTRAL = PMRSettings(estimator="spectral")


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=60.0)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    rec = mpmkit.simulate(scenario="paper", excitation="dither", hours=args.hours, seed=7)
    m = rec.model
    ts = m.sample_time
    yhat = m.G.channel_outputs(rec.du, ts)
    x = np.vstack([yhat.reshape(9, -1), rec.dy.T, rec.dr.T])
    nperseg = 4096

    def ours():
        return cross_spectral_matrix(x, fs=1 / ts, nperseg=nperseg, detrend="linear")

    def per_pair():
        n = x.shape[0]
        out = np.empty((n, n, nperseg // 2 + 1), dtype=complex)
        for a in range(n):
            for b in range(n):
                f = signal.csd(x[a], x[b], fs=1 / ts, nperseg=nperseg, detrend="linear")
                out[a, b] = f[1]
        return out

    diff = np.max(np.abs(ours().S - per_pair())) / np.max(np.abs(per_pair()))
    t_ours, t_pair = best(ours, args.repeat), best(per_pair, max(1, args.repeat // 2))
    noise = {"PSE": 5e-4, "JT": 5e-4, "SLEV": 0.05}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t_pcc = best(lambda: partial_correlation(rec), args.repeat)
        print(f"best of {args.repeat} runs; mill, paper scenario, dither, realistic noise")
        for hours in (24.0, 60.0):
            noisy = mpmkit.simulate(scenario="paper", hours=hours, seed=7, noise=noise)
            t_td = best(lambda r=noisy: estimate_pmr(r), args.repeat)
            t_sp = best(lambda r=noisy: estimate_pmr(r, SPECTRAL), args.repeat)
            print(
                f"  estimate_pmr {hours:4g} h: time-domain {t_td:6.3f} s, spectral {t_sp:6.3f} s "
                f"(ratio {t_td / t_sp:4.2f})"
            )
    print(f"mill, paper scenario, dither, {args.hours:g} h = {rec.n_samples} samples")
    print(f"  partial_correlation                 {t_pcc:7.3f} s")
    print(f"  cross-spectral matrix, 15 signals   {t_ours * 1e3:7.1f} ms (one FFT pass)")
    print(f"  same by scipy.signal.csd per pair   {t_pair * 1e3:7.1f} ms (225 calls)")
    print(f"  ratio per-pair / one pass           {t_pair / t_ours:7.1f}x")
    print(f"  largest relative difference         {diff:.1e}")


if __name__ == "__main__":
    main()
