"""Spectral core against scipy.signal and analytic facts (paper eq. 13–17)."""

import numpy as np
import pytest
from scipy import signal

from mpmkit.detection import (
    coherence,
    conditioned_spectra,
    cross_spectral_matrix,
    multiple_coherence,
    partial_coherence,
    regression_frf,
)


@pytest.fixture(scope="module")
def two_input_system():
    """y = h1 * x1 + h2 * x2 with correlated inputs (short FIRs: no leakage to speak of)."""
    rng = np.random.default_rng(0)
    n = 2**15
    e = rng.standard_normal((2, n))
    x1 = e[0]
    x2 = 0.8 * e[0] + 0.6 * signal.lfilter([1.0], [1.0, -0.5], e[1])  # correlated with x1
    h1, h2 = np.array([0.0, 1.0, 0.5]), np.array([2.0, -1.0])
    y = signal.lfilter(h1, [1.0], x1) + signal.lfilter(h2, [1.0], x2)
    return np.vstack([x1, x2, y]), h1, h2


def test_cross_spectral_matrix_equals_scipy_csd_for_every_pair():
    rng = np.random.default_rng(1)
    x = rng.standard_normal((3, 5000))
    x[1] += 0.5 * x[0]
    cs = cross_spectral_matrix(x, fs=2.0, nperseg=256, detrend="constant")
    for a in range(3):
        for b in range(3):
            f, ref = signal.csd(x[a], x[b], fs=2.0, nperseg=256, detrend="constant")
            # the same Welch averages by our FFTs and scipy's: round-off of sums over 39
            # segments on O(1) densities, ~1e-15; 1e-10 relative, 1e-14 near zeros
            np.testing.assert_allclose(cs.freqs, f)
            np.testing.assert_allclose(cs.S[a, b], ref, rtol=1e-10, atol=1e-14)
    # swapping the arguments conjugates (scipy: csd(a, b) = E[A* B])
    np.testing.assert_allclose(cs.S[1, 0], cs.S[0, 1].conj())  # exact up to round-off


def test_coherence_of_a_signal_with_itself_is_one_and_of_independent_noise_small():
    rng = np.random.default_rng(2)
    x = rng.standard_normal((2, 2**14))
    cs = cross_spectral_matrix(x, fs=1.0, nperseg=256)
    np.testing.assert_allclose(coherence(cs.S, 0, 0), 1.0)  # |S|²/(S S): round-off
    # E[γ²] of independent signals is about 1/n_averages (3× it: far in its tail)
    assert np.mean(coherence(cs.S, 0, 1)) < 3.0 / cs.n_averages


def test_multi_input_frf_recovers_both_filters(two_input_system):
    x, h1, h2 = two_input_system
    cs = cross_spectral_matrix(x, fs=1.0, nperseg=512, detrend=False)
    est = regression_frf(cs, [0, 1], 2)
    w = cs.omega
    for k, h in enumerate((h1, h2)):
        _, true = signal.freqz(h, worN=w)
        # noise-free FIR filters: the only error is Welch leakage at 512-point segments
        # (bias ~1/nperseg of the peak): 0.5 % of the largest gain
        np.testing.assert_allclose(est.H[:, k], true, rtol=0, atol=5e-3 * np.abs(true).max())
    assert np.all(multiple_coherence(cs.S, [0, 1], 2) > 0.999)  # noise-free: 1 up to leakage


def test_pcsd_ratio_of_eq_17_equals_the_multi_input_entry(two_input_system):
    x, _, _ = two_input_system
    cs = cross_spectral_matrix(x, fs=1.0, nperseg=512)
    est = regression_frf(cs, [0, 1], 2)
    for j, other in ((0, [1]), (1, [0])):
        C = conditioned_spectra(cs.S, [j, 2], other)  # eq. 16 given Z = the other input
        # two algebraic forms of one 2 × 2 solve per frequency (well conditioned inputs):
        # round-off, ~1e-14; 1e-9
        np.testing.assert_allclose(C[0, 1] / C[0, 0].real, est.H[:, j], rtol=1e-9)


def test_partial_coherence_removes_a_shared_confounder():
    rng = np.random.default_rng(3)
    n = 2**15
    z = rng.standard_normal(n)
    a = z + 0.3 * rng.standard_normal(n)
    b = signal.lfilter([0.5, 0.5], [1.0], z) + 0.3 * rng.standard_normal(n)
    cs = cross_spectral_matrix(np.vstack([a, b, z]), fs=1.0, nperseg=256)
    # physical margins: the confounded coherence ~0.8; the partial one ~1/n_averages, 3×
    assert np.median(coherence(cs.S, 0, 1)) > 0.6
    assert np.median(partial_coherence(cs.S, 0, 1, [2])) < 3.0 / cs.n_averages


def test_instrumented_frf_is_unbiased_when_noise_feeds_back():
    """y = 2 x + v with x = r − 0.5 v (feedback of the noise): direct LS is biased, IV not."""
    rng = np.random.default_rng(4)
    n = 2**16
    r, v = rng.standard_normal((2, n))
    x = r - 0.5 * v
    y = 2.0 * x + v
    cs = cross_spectral_matrix(np.vstack([x, y, r]), fs=1.0, nperseg=256)
    direct = regression_frf(cs, [0], 1)
    iv = regression_frf(cs, [0], 1, instruments=[2])
    assert abs(np.median(direct.H[:, 0].real) - 2.0) > 0.3  # analytic bias: −0.5/1.25 = −0.4
    # the median of 129 IV estimates, each with SE ≈ 1/√n_averages ≈ 0.05: its SE under
    # 0.01 (0.02 is over 2 SEs, and 20× below the bias 0.4); a 95 % interval covers at
    # least 90 % of the frequencies
    assert abs(np.median(iv.H[:, 0].real) - 2.0) < 0.02
    inside = np.abs(iv.H[:, 0] - 2.0) <= 1.96 * iv.stderr[:, 0]
    assert inside.mean() > 0.9


def test_segments_split_at_gaps_are_averaged_not_joined():
    rng = np.random.default_rng(5)
    x = rng.standard_normal((2, 4000))
    whole = cross_spectral_matrix(x, fs=1.0, nperseg=256)
    parts = cross_spectral_matrix([x[:, :2000], x[:, 2000:]], fs=1.0, nperseg=256)
    assert parts.n_averages < whole.n_averages  # no segment straddles the split
    # the same white noise averaged over fewer segments: its mean density within ~3 %, 10 %
    np.testing.assert_allclose(parts.S[0, 0].mean(), whole.S[0, 0].mean(), rtol=0.1)


def test_ratio_fit_intervals_cover_95_percent_with_exact_complex_errors():
    """Π̂ = Π + complex noise whose standard error (of the complex value) is given exactly:
    each real and imaginary part then carries half its variance, so the 95 % intervals of
    the fitted gain and time-constant ratios must cover the truth about 95 % of the time.
    Intervals that ignore the halving are √2 too wide and cover 99.4 %; over 200 draws the
    two are told apart by the [0.92, 0.98] window (measured 0.985 and 0.995 with the √2)."""
    from mpmkit.detection import fit_channel
    from mpmkit.models import Element

    ts = 1.0
    model, plant = Element.fotd(2.0, 5.0, 1.0), Element.fotd(2.6, 6.5, 1.0)
    omega = np.linspace(0.02, 1.2, 150)
    true = plant.discretize(ts).freqresp(omega) / model.discretize(ts).freqresp(omega)
    se = 0.03 * np.abs(true)
    K, tau = plant.static_gain / model.static_gain, plant.time_constant / model.time_constant
    rng = np.random.default_rng(4)
    hits, n = np.zeros(2), 200
    for _ in range(n):
        noise = (rng.standard_normal(omega.size) + 1j * rng.standard_normal(omega.size)) / 2**0.5
        f = fit_channel(model, omega, true + se * noise, se, ts)
        for k, (v, t) in enumerate(((f.gain, K), (f.dynamics, tau))):
            hits[k] += v.ci[0] <= t <= v.ci[1]
    coverage = hits / n
    assert np.all((coverage >= 0.92) & (coverage <= 0.98)), coverage


def test_the_spectral_ratio_of_a_sum_of_elements_is_plant_over_model():
    from mpmkit.detection._ratio import ratio_response
    from mpmkit.models import Element, SumElement

    model = SumElement([Element.fotd(1.5, 2.0, 1.0), Element.fotd(-4.0, 12.0, 3.0)])
    w = np.linspace(0.01, 3.0, 40)
    got = ratio_response(model, w, 1.0, 1.3, 0.1, 1.5)
    # each part's exact ZOH response, ρ k_r/(s + α_r α_p/α_ref), delays + 1.5, summed
    scale = 0.1 / model.alpha
    plant = SumElement([Element(1.3 * p.k, p.alpha * scale, p.theta + 1.5) for p in model.parts])
    want = plant.discretize(1.0).freqresp(w) / model.discretize(1.0).freqresp(w)
    np.testing.assert_allclose(got, want, rtol=1e-12)  # two closed forms: round-off
