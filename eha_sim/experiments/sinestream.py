"""Stepped-sine ("sinestream") measurement of a frequency response on sampled signals.

A nonlinear actuator is measured one frequency at a time, as Simulink's `frestimate` does with
a sinestream: the sine runs until the transient has died down, then whole periods are fitted.
The fit is linear least squares on a constant, a linear trend (what is left of a slow mode, so
that it does not leak into the fundamental) and the first harmonics; the fundamental's complex
amplitude gives gain and phase, the higher ones the harmonic distortion.
"""

from __future__ import annotations

import math

import numpy as np

HARMONICS = 5  # fitted; 2..HARMONICS make the distortion


def period_samples(frequency: float, dt: float, periods: int) -> int:
    """Samples of `periods` whole periods of a sine at `frequency` (any frequency: the window
    holds the periods to half a sample, and the least-squares fit of `harmonics` is exact on
    any window for a signal of its terms)."""
    return max(2, round(periods / (frequency * dt)))


def harmonics(t: np.ndarray, y: np.ndarray, frequency: float, count: int = HARMONICS) -> np.ndarray:
    """Complex amplitudes c_h of y ~ a + b t + sum Re(c_h exp(i 2 pi h f t)), h = 1..count
    (harmonics at or above the Nyquist frequency of the samples are left out, as 0)."""
    dt = float(t[1] - t[0])
    usable = [h for h in range(1, count + 1) if h * frequency * dt < 0.5 - 1e-6]
    tc = t - t.mean()
    w = 2 * math.pi * frequency * t
    cols = [np.ones_like(t), tc / (tc.max() or 1.0)]
    for h in usable:
        cols += [np.cos(h * w), np.sin(h * w)]
    coef, *_ = np.linalg.lstsq(np.column_stack(cols), y, rcond=None)
    out = np.zeros(count, dtype=complex)
    for j, h in enumerate(usable):
        a, b = coef[2 + 2 * j], coef[3 + 2 * j]
        out[h - 1] = complex(a, -b)  # a cos + b sin = Re((a - i b) exp(i w))
    return out


def distortion(c: np.ndarray) -> float:
    """Total harmonic distortion: the harmonics' RMS over the fundamental's."""
    return float(np.sqrt(np.sum(np.abs(c[1:]) ** 2)) / abs(c[0])) if abs(c[0]) > 0 else math.inf


def response(t: np.ndarray, u: np.ndarray, y: np.ndarray, frequency: float) -> tuple[complex, float]:
    """(Y_1 / U_1, distortion of y): the fundamental's ratio of output to input."""
    cu, cy = harmonics(t, u, frequency), harmonics(t, y, frequency)
    return complex(cy[0] / cu[0]), distortion(cy)


def db(h) -> np.ndarray:
    return 20 * np.log10(np.abs(h))


def unwrapped_deg(phase_deg) -> np.ndarray:
    """Phases (deg) along a frequency axis, unwrapped: no jump of 360 between neighbours."""
    return np.degrees(np.unwrap(np.radians(np.asarray(phase_deg, dtype=float))))


def phase_deg(h) -> np.ndarray:
    """The unwrapped phase (deg) of complex responses along a frequency axis."""
    return unwrapped_deg(np.degrees(np.angle(h)))


def crossing(f: np.ndarray, y: np.ndarray, level: float) -> float:
    """The first frequency where y falls through `level`, interpolated in log f (nan: none)."""
    below = np.nonzero(y < level)[0]
    if not len(below) or below[0] == 0:
        return math.nan
    k = below[0]
    x0, x1 = math.log(f[k - 1]), math.log(f[k])
    return math.exp(x0 + (level - y[k - 1]) / (y[k] - y[k - 1]) * (x1 - x0))


def phase_crossing(f: np.ndarray, phase: np.ndarray, level: float, max_step: float) -> dict:
    """Where an unwrapped phase (deg) first falls through `level`: {"hz": the frequency,
    interpolated in log f} where the two points around it differ by at most `max_step` deg;
    where they differ by more the phase jumps there and nothing says where it would cross:
    {"hz": nan, "jump": [f_before, f_after, phase_before, phase_after]}. {"hz": nan} where
    it never falls through."""
    below = np.nonzero(phase < level)[0]
    if not len(below) or below[0] == 0:
        return {"hz": math.nan}
    k = below[0]
    if phase[k - 1] - phase[k] > max_step:
        return {"hz": math.nan, "jump": [float(f[k - 1]), float(f[k]), float(phase[k - 1]),
                                         float(phase[k])]}
    return {"hz": crossing(f[k - 1:k + 1], phase[k - 1:k + 1], level)}
