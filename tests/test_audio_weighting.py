"""A-weighting accuracy: IEC 61672-1 nominal curve, class 1 limits, the digital design, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from quietpaw.audio.weighting import (
    A_WEIGHTING_ACCURACY_DB,
    NOMINAL_FREQUENCIES_HZ,
    a_weighting_band_hz,
    a_weighting_db,
    a_weighting_sos,
    apply_weighting,
    check_weighting,
    class1_limits_db,
    exact_frequency_hz,
)

# IEC 61672-1:2013 Table 3, A-weighting design goals (dB, one decimal) at the nominal
# one-third-octave frequencies 10 Hz .. 20 kHz, typed in independently of the module.
TABLE3_A_DB = (
    -70.4, -63.4, -56.7, -50.5, -44.7, -39.4, -34.6, -30.2, -26.2, -22.5, -19.1, -16.1,
    -13.4, -10.9, -8.6, -6.6, -4.8, -3.2, -1.9, -0.8, 0.0, 0.6, 1.0, 1.2, 1.3, 1.2, 1.0,
    0.5, -0.1, -1.1, -2.5, -4.3, -6.6, -9.3,
)
AUDIO_BAND = tuple(f for f in NOMINAL_FREQUENCIES_HZ if 20.0 <= f <= 16000.0)


def response_db(sos: np.ndarray, freqs_hz, fs: float) -> np.ndarray:
    _, h = signal.sosfreqz(sos, worN=np.asarray(freqs_hz, dtype=float), fs=fs)
    return 20 * np.log10(np.abs(h))


def deviation_db(sos: np.ndarray, freqs_hz, fs: float) -> np.ndarray:
    return response_db(sos, freqs_hz, fs) - a_weighting_db(np.asarray(freqs_hz, dtype=float))


def within_class1(nominal_hz, dev_db) -> np.ndarray:
    upper, lower = class1_limits_db(np.asarray(nominal_hz, dtype=float))
    return (dev_db <= upper) & (dev_db >= lower)


def bare_bilinear_sos(fs: float) -> np.ndarray:
    """The design this module used before: every pole and zero through the bilinear transform."""
    w = 2 * np.pi * np.array([20.598997, 20.598997, 107.65265, 737.86223, 12194.217, 12194.217])
    sos = signal.zpk2sos(*signal.bilinear_zpk(np.zeros(4), -w, 1.0, fs))
    sos[0, :3] /= 10 ** (response_db(sos, [1000.0], fs)[0] / 20)
    return sos


def sine_gain_db(freq_hz: float, fs: float) -> float:
    """Gain of apply_weighting on a real 0.5 s sine, RMS over 0.2 .. 0.5 s (past the transient)."""
    t = np.arange(round(0.5 * fs)) / fs
    x = np.sin(2 * np.pi * freq_hz * t)
    y = apply_weighting(x, fs, "A")
    steady = slice(round(0.2 * fs), None)
    return 10 * math.log10(np.mean(y[steady] ** 2) / np.mean(x[steady] ** 2))


def test_nominal_curve_reproduces_the_iec_table_at_exact_frequencies():
    got = a_weighting_db(exact_frequency_hz(np.array(NOMINAL_FREQUENCIES_HZ)))
    assert np.round(got, 1) == pytest.approx(TABLE3_A_DB, abs=1e-9)
    assert float(a_weighting_db(1000.0)) == pytest.approx(0.0, abs=1e-12)
    assert exact_frequency_hz(16000.0) == pytest.approx(15848.93, abs=0.01)


def test_class1_limit_table_values_and_bad_frequency():
    upper, lower = class1_limits_db([1000.0, 16000.0, 20000.0])
    assert upper.tolist() == [0.7, 2.5, 3.0] and lower.tolist() == [-0.7, -16.0, -math.inf]
    assert len(NOMINAL_FREQUENCIES_HZ) == 34 and NOMINAL_FREQUENCIES_HZ[0] == 10.0
    with pytest.raises(ValueError, match="1234.0"):
        class1_limits_db(1234.0)


@pytest.mark.parametrize("fs", [44100.0, 48000.0])
def test_design_is_within_class1_and_the_accuracy_claim_from_20_hz_to_16_khz(fs):
    sos = a_weighting_sos(fs)
    nominal = np.array(AUDIO_BAND)
    for freqs in (exact_frequency_hz(nominal), nominal):  # the standard's exact frequencies, and the round ones
        dev = deviation_db(sos, freqs, fs)
        assert within_class1(nominal, dev).all(), dict(zip(nominal, np.round(dev, 3)))
        assert np.abs(dev).max() <= A_WEIGHTING_ACCURACY_DB, dict(zip(nominal, np.round(dev, 3)))
    dense = np.geomspace(20.0, 16000.0, 2000)  # and between the table's frequencies
    assert np.abs(deviation_db(sos, dense, fs)).max() <= A_WEIGHTING_ACCURACY_DB
    # the whole table up to 20 kHz (20 kHz: only the +3.0 dB upper limit applies)
    full = np.array(NOMINAL_FREQUENCIES_HZ)
    assert within_class1(full, deviation_db(sos, exact_frequency_hz(full), fs)).all()


@pytest.mark.parametrize("fs", [44100.0, 48000.0])
@pytest.mark.parametrize("freq_hz", [10000.0, 16000.0])
def test_real_sine_through_apply_weighting_matches_nominal(fs, freq_hz):
    dev = sine_gain_db(freq_hz, fs) - float(a_weighting_db(freq_hz))
    upper, lower = class1_limits_db(freq_hz)
    assert lower <= dev <= upper
    assert abs(dev) <= A_WEIGHTING_ACCURACY_DB  # the bare bilinear design: -1.50 / -8.5 dB at 44.1 kHz


@pytest.mark.parametrize("fs", [44100.0, 48000.0, 16000.0])
def test_zero_db_at_1_khz(fs):
    assert response_db(a_weighting_sos(fs), [1000.0], fs)[0] == pytest.approx(0.0, abs=1e-9)
    assert sine_gain_db(1000.0, fs) == pytest.approx(0.0, abs=0.1)


def test_the_bare_bilinear_design_fails_these_checks():
    # At 44.1 kHz the old design reads -1.50 dB at 10 kHz and -8.5 dB at 16 kHz from nominal
    # (-3.99 and -15.2 dB where IEC says -2.5 and -6.6): the accuracy check above catches it...
    old = bare_bilinear_sos(44100.0)
    dev = deviation_db(old, [10000.0, 16000.0], 44100.0)
    assert dev[0] == pytest.approx(-1.50, abs=0.02) and dev[1] == pytest.approx(-8.6, abs=0.1)
    assert (np.abs(dev) > A_WEIGHTING_ACCURACY_DB).all()
    # ...but class 1 alone does not at 44.1 kHz (limits -3.0 dB at 10 kHz, -16 dB at 16 kHz),
    assert within_class1([10000.0, 16000.0], dev).all()
    # while at 32 kHz it breaks class 1 at 10 and 12.5 kHz (-3.7 and -10.3 dB), where the new one holds.
    nominal = np.array([f for f in NOMINAL_FREQUENCIES_HZ if exact_frequency_hz(f) <= a_weighting_band_hz(32000.0)])
    assert nominal[-1] == 12500.0
    old_ok = within_class1(nominal, deviation_db(bare_bilinear_sos(32000.0), exact_frequency_hz(nominal), 32000.0))
    assert nominal[~old_ok].tolist() == [10000.0, 12500.0]
    assert within_class1(nominal, deviation_db(a_weighting_sos(32000.0), exact_frequency_hz(nominal), 32000.0)).all()


@pytest.mark.parametrize("fs", [2500.0, 8000.0, 16000.0, 22050.0, 32000.0, 96000.0, 192000.0])
def test_other_rates_meet_the_claim_up_to_the_guaranteed_band(fs):
    sos = a_weighting_sos(fs)
    top = a_weighting_band_hz(fs)
    assert top == pytest.approx(min(20000.0, 0.45 * fs))
    dense = np.geomspace(10.0, top, 1500)
    assert np.abs(deviation_db(sos, dense, fs)).max() <= A_WEIGHTING_ACCURACY_DB
    nominal = np.array([f for f in NOMINAL_FREQUENCIES_HZ if exact_frequency_hz(f) <= top])
    assert within_class1(nominal, deviation_db(sos, exact_frequency_hz(nominal), fs)).all()
    poles = np.concatenate([np.roots(section[3:]) for section in sos])
    assert np.abs(poles).max() < 1  # stable


def test_output_has_the_input_length_and_no_delay():
    fs = 44100.0
    for n in (1, 7, 4410):
        assert apply_weighting(np.ones(n), fs, "A").shape == (n,)
    assert apply_weighting(np.ones((2, 300)), fs, "A").shape == (2, 300)
    impulse = np.zeros(2000)
    impulse[500] = 1.0
    y = apply_weighting(impulse, fs, "A")
    assert np.all(y[:500] == 0.0) and 500 <= int(np.argmax(np.abs(y))) <= 502  # causal, no delay to speak of
    z = np.arange(5.0)
    assert apply_weighting(z, fs, "Z") is z


def test_bad_weighting_name_and_too_low_sample_rate_raise_naming_the_value():
    with pytest.raises(ValueError, match="'B'"):
        check_weighting("B")
    with pytest.raises(ValueError, match="'a'"):
        apply_weighting(np.zeros(10), 44100.0, "a")  # type: ignore[arg-type]
    for rate in (2000.0, 1000.0, float("nan")):
        with pytest.raises(ValueError, match=f"sample rate {rate!r} Hz"):
            a_weighting_sos(rate)
    with pytest.raises(ValueError, match="sample rate 800.0 Hz"):
        apply_weighting(np.zeros(10), 800, "A")
    with pytest.raises(ValueError, match="sample rate 1500.0 Hz"):
        a_weighting_band_hz(1500.0)
