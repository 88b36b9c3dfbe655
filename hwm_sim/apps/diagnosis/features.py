"""Features a vibration engineer trusts, computed identically on rig data and on its replay.

Per run, with windows taken from the RIG's tachometer (so sim and rig are cut the same way):

* ``steady@<rpm>``: order tracking against the drum angle (1x, 2x, 3x as complex amplitudes,
  phase relative to the LVDT-x 1x so an unknown encoder zero cancels), static offsets,
  Table 3.2 statistics (max, min, revolution amplitude), 1x orbit shape (semi-axes, tilt);
* ``runup <lo>-<hi>rpm``: 1x per speed band during the run-up (the resonance passage), and
  the run-up peak of x and y with the speed at the peak.

The noise floor comes from the rig data only: the scatter of every steady feature over four
blocks of whole revolutions (which also catches slow drifts and cycle-to-cycle variation),
bounded below by the standard error implied by the white sensor noise (from fourth
differences, robust to the friction's sharp edges; for the max/min statistics, by the
outward bias that noise gives an extreme); it is pooled by the median over the runs asked
for (the diagnosis: its training runs).
Run-up features have no repeats, so their white-noise standard error is scaled by the same
channel's excess factor (block scatter / white-noise error) seen in the steady windows.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from hwm_sim.core.runup import run_up
from hwm_sim.core.samples import RigSamples
from hwm_sim.core.spin_profile import RPM
from hwm_sim.core.steady_state import revolution_amplitudes

ORDERS = (1, 2, 3)
BAND_EDGES_RPM = (60, 150, 250, 350, 450, 550, 650, 750, 850, 1000, 1200)
STEADY_MAX_S = 4.0
STEADY_MIN_REVS = 8
BLOCKS = 4
FOURTH_DIFF_VAR = 70.0       # variance of (1, -4, 6, -4, 1) applied to unit white noise

# features used for fitting (the others are derived from them or descriptive, and would
# count the same information twice)
FIT_FEATURES = {f"order{k}_{part}" for k in ORDERS for part in ("re", "im")} | {"offset", "runup_1x_re",
                                                                                  "runup_1x_im"}


@dataclass(frozen=True)
class Band:
    regime: str
    t0: float
    t1: float


@dataclass
class Windows:
    steady: Band | None
    bands: list[Band] = field(default_factory=list)


def channel_matrix(rig: RigSamples) -> tuple[list[str], np.ndarray, set[str]]:
    """Names, (N, C) readings and the names of channels with an offset (not AC-coupled)."""
    names = ["x", "y", *rig.loadcell]
    dc = set(names)
    names += [f"accel{n + 1}_{axis}" for n in range(rig.accel.shape[1]) for axis in "xyz"]
    # blocks, not one column at a time: the accelerometers' (N, P, 3) rows are their columns in order
    Y = np.concatenate([rig.lvdt, *(v[:, None] for v in rig.loadcell.values()), rig.accel.reshape(len(rig), -1)],
                       axis=1)
    return names, Y, dc


def windows_for(rig: RigSamples) -> Windows:
    """Steady window (last <= 4 s at the final speed) and run-up bands, from the drum trace."""
    t, w = rig.t, rig.drum_speed
    final = float(np.median(w[t >= t[-1] - 1.0]))
    steady = None
    bands = []
    if final > 1.0:
        off = np.abs(w - final) > 0.01 * final
        start = t[np.flatnonzero(off)[-1]] + 0.5 if off.any() else t[0]
        t0 = max(start, t[-1] - STEADY_MAX_S)
        sel = t >= t0
        if sel.sum() > 10 and (rig.drum_angle[sel][-1] - rig.drum_angle[sel][0]) / (2 * math.pi) >= STEADY_MIN_REVS:
            steady = Band(f"steady@{final / RPM:.0f}rpm", float(t0), float(t[-1]))
        reached = np.flatnonzero(w >= 0.95 * final)
        t_end = t[reached[0]] if len(reached) else t[-1]
        edges = [e for e in BAND_EDGES_RPM if e * RPM < 0.95 * final]
        for lo, hi in itertools.pairwise(edges):
            inside = (w >= lo * RPM) & (w < hi * RPM) & (t <= t_end)
            if inside.sum() < 10:
                continue
            i0, i1 = np.flatnonzero(inside)[[0, -1]]
            if (rig.drum_angle[i1] - rig.drum_angle[i0]) / (2 * math.pi) >= 3:
                bands.append(Band(f"runup {lo}-{hi}rpm", float(t[i0]), float(t[i1])))
    return Windows(steady, bands)


# design matrices of _orders (and their Gram matrices) by the bytes of (theta, t) and the orders:
# every replay of a run reads the same drum angles at the same stamps (the drum follows the run's
# measured speed, whatever the model), so each window's regressors are built once, not at every
# evaluation point of a fit.  A few windows per run; the memo starts afresh when full.
_DESIGNS: dict = {}
DESIGN_MEMO = 64


def _design(theta: np.ndarray, t: np.ndarray, orders) -> tuple[np.ndarray, np.ndarray]:
    key = (theta.tobytes(), t.tobytes(), tuple(orders))
    design = _DESIGNS.get(key)
    if design is None:
        tau = t - t.mean()
        cols = [np.ones_like(t), tau]
        for k in orders:
            cols += [np.cos(k * theta), np.sin(k * theta)]
        A = np.stack(cols, axis=1)
        G = A.T @ A
        A.flags.writeable = G.flags.writeable = False     # shared by every caller (and thread)
        if len(_DESIGNS) >= DESIGN_MEMO:
            _DESIGNS.clear()
        design = _DESIGNS[key] = A, G
    return design


def _orders(theta: np.ndarray, t: np.ndarray, y: np.ndarray, orders=ORDERS):
    """(offset (C,), complex amplitudes (K, C)) of y (N, C): y ~ c0 + c1 t + sum Re(c_k e^{ik theta})."""
    A, G = _design(theta, t, orders)
    # normal equations: the regressors are few and well conditioned, and one factorisation
    # serves every channel (an SVD per call was most of the replay's feature time)
    coef = np.linalg.solve(G, A.T @ y)
    amps = np.array([coef[2 + 2 * i] - 1j * coef[3 + 2 * i] for i in range(len(orders))])
    return coef[0], amps


def _orbit(cx: complex, cy: complex) -> tuple[float, float, float]:
    """Semi-axes and tilt (rad, of the major axis from x towards y) of the 1x x-y ellipse."""
    m = np.array([[cx.real, -cx.imag], [cy.real, -cy.imag]])
    u, s, _ = np.linalg.svd(m)
    tilt = math.atan2(u[1, 0], u[0, 0])
    tilt = (tilt + math.pi / 2) % math.pi - math.pi / 2   # an axis has no direction
    return float(s[0]), float(s[1]), tilt


def steady_features(rig: RigSamples, t: np.ndarray, band: Band, names, Y, dc, sel=None) -> dict:
    """Steady features of ``band``, from the scans ``sel`` (default: the band's); ``t`` is ``rig.t``."""
    if sel is None:
        sel = (t >= band.t0) & (t <= band.t1)
    theta, y = rig.drum_angle[sel], Y[sel]
    offset, amps = _orders(theta, t[sel], y)
    ref = amps[0, 0] / abs(amps[0, 0]) if abs(amps[0, 0]) > 0 else 1.0
    dc_cols = [c for c, ch in enumerate(names) if ch in dc]
    t32_amp = dict(zip(dc_cols, revolution_amplitudes(y[:, dc_cols], theta)))
    out = {}
    for c, ch in enumerate(names):
        for i, k in enumerate(ORDERS):
            z = amps[i, c] * np.conj(ref) ** k
            out[(band.regime, ch, f"order{k}_re")] = z.real
            if not (c == 0 and k == 1):      # x's 1x is the phase reference: its imaginary part is 0
                out[(band.regime, ch, f"order{k}_im")] = z.imag
        if ch in dc:
            out[(band.regime, ch, "offset")] = offset[c]
            v = y[:, c]
            out[(band.regime, ch, "t32_max")] = float(v.max())
            out[(band.regime, ch, "t32_min")] = float(v.min())
            out[(band.regime, ch, "t32_amp")] = t32_amp[c]
    major, minor, tilt = _orbit(amps[0, 0], amps[0, 1])
    out[(band.regime, "orbit", "orbit_major")] = major
    out[(band.regime, "orbit", "orbit_minor")] = minor
    out[(band.regime, "orbit", "orbit_tilt")] = tilt
    return out


def runup_features(rig: RigSamples, t: np.ndarray, bands: list[Band], names, Y) -> dict:
    """Run-up features of ``bands``; ``t`` is ``rig.t``."""
    out = {}
    for band in bands:
        sel = (t >= band.t0) & (t <= band.t1)
        _, amps = _orders(rig.drum_angle[sel], t[sel], Y[sel], orders=(1,))
        ref = amps[0, 0] / abs(amps[0, 0]) if abs(amps[0, 0]) > 0 else 1.0
        for c, ch in enumerate(names):
            z = amps[0, c] * np.conj(ref)
            out[(band.regime, ch, "runup_1x_re")] = z.real
            if c:
                out[(band.regime, ch, "runup_1x_im")] = z.imag
    if bands:
        end = t <= bands[-1].t1
        ru = run_up(rig.lvdt[end], rig.drum_angle[end], rig.drum_speed[end])
        for i, ch in enumerate(("x", "y")):
            if math.isfinite(ru.peak_m[i]):
                out[("runup", ch, "runup_peak")] = ru.peak_m[i]
                out[("runup", ch, "runup_peak_rpm")] = ru.peak_speed_rad_s[i] / RPM
    return out


def run_features(rig: RigSamples, windows: Windows, drop_channels=()) -> dict:
    """Feature key (regime, channel, feature) -> value for one run."""
    names, Y, dc = channel_matrix(rig)
    t = rig.t     # computed from the stamps on every access: once here
    out = {}
    if windows.steady is not None:
        out.update(steady_features(rig, t, windows.steady, names, Y, dc))
    out.update(runup_features(rig, t, windows.bands, names, Y))
    if drop_channels:
        out = {k: v for k, v in out.items() if k[1] not in drop_channels}
    return out


def white_noise(Y: np.ndarray) -> np.ndarray:
    """Per-channel sigma of white noise from fourth differences (median absolute deviation)."""
    d4 = np.diff(Y, n=4, axis=0)
    mad = np.median(np.abs(d4 - np.median(d4, axis=0)), axis=0)
    return 1.4826 * mad / math.sqrt(FOURTH_DIFF_VAR)


def run_noise(rig: RigSamples, windows: Windows) -> dict:
    """Feature key -> (block sigma or None, white-noise standard error) for one rig run."""
    names, Y, dc = channel_matrix(rig)
    sw = dict(zip(names, white_noise(Y)))
    t = rig.t
    out = {}
    if windows.steady is not None:
        band = windows.steady
        sel = (t >= band.t0) & (t <= band.t1)
        n = int(sel.sum())
        idx = np.flatnonzero(sel)
        rev = np.floor((rig.drum_angle[idx] - rig.drum_angle[idx[0]]) / (2 * math.pi))
        blocks = []
        for b in range(BLOCKS):
            lo, hi = rev[-1] * b / BLOCKS, rev[-1] * (b + 1) / BLOCKS
            mask = np.zeros(len(t), bool)
            mask[idx[(rev >= lo) & (rev < hi)]] = True
            blocks.append(steady_features(rig, t, band, names, Y, dc, sel=mask))
        for key in blocks[0]:
            vals = np.array([blk[key] for blk in blocks])
            if key[2] == "orbit_tilt":
                vals = np.angle(np.exp(2j * (vals - vals[0]))) / 2
            ch = key[1]
            if ch not in sw:
                se = 0.0
            elif key[2].startswith("t32"):
                # an extreme of N noisy scans sits ~sigma sqrt(2 ln N) out: noise biases the
                # Table 3.2 statistics of the rig (not of the noise-free replay) by that much
                se = sw[ch] * math.sqrt(2.0 * math.log(n))
            else:
                se = sw[ch] * math.sqrt(2.0 / n)
            out[key] = (float(np.std(vals, ddof=1) / math.sqrt(BLOCKS)), se)
    for band in windows.bands:
        n = int(((t >= band.t0) & (t <= band.t1)).sum())
        for ch in names:
            for part in ("re", "im"):
                out[(band.regime, ch, f"runup_1x_{part}")] = (None, sw[ch] * math.sqrt(2.0 / n))
    if windows.bands:
        end = t <= windows.bands[-1].t1
        ru = run_up(rig.lvdt[end], rig.drum_angle[end], rig.drum_speed[end])
        step = np.abs(np.diff(ru.speed_rad_s))
        for i, ch in enumerate(("x", "y")):
            if not math.isfinite(ru.peak_m[i]) or not len(step):
                continue
            at = min(int(np.searchsorted(ru.speed_rad_s, ru.peak_speed_rad_s[i])), len(step) - 1)
            out[("runup", ch, "runup_peak")] = (None, sw[ch])
            # the speed gained in one revolution is how finely the peak's speed is located
            out[("runup", ch, "runup_peak_rpm")] = (None, float(step[at]) / RPM)
    return out


def _pool_key(regime: str, channel: str, feature: str) -> tuple:
    kind = "steady" if regime.startswith("steady") else "runup"
    return kind, channel, feature


def noise_floor(rigs: dict[str, RigSamples], windows: dict[str, Windows]) -> dict:
    """(run, regime, channel, feature) -> sigma for every feature of every rig run, pooled over all."""
    return pooled_floor({r: run_noise(rigs[r], windows[r]) for r in rigs})


def pooled_floor(per_run: dict[str, dict], pool=None) -> dict:
    """Noise floor of every run's features from :func:`run_noise` estimates, pooled (median)
    over the runs in ``pool`` only (default: all).  The diagnosis pools over its training
    runs, so the floor its test runs are scored against used no test data."""
    pool = set(per_run if pool is None else pool)
    pooled: dict[tuple, list[float]] = {}
    excess: dict[str, list[float]] = {}
    for r, noise in per_run.items():
        if r not in pool:
            continue
        for (regime, ch, feat), (block, se) in noise.items():
            if block is None:
                continue
            pooled.setdefault(_pool_key(regime, ch, feat), []).append(max(block, se or 0.0))
            if feat.startswith("order") and se:
                excess.setdefault(ch, []).append(block / se)
    factor = {ch: max(1.0, float(np.median(v))) for ch, v in excess.items()}
    out = {}
    for r, noise in per_run.items():
        for (regime, ch, feat), (block, se) in noise.items():
            key = _pool_key(regime, ch, feat)
            if block is not None:
                # a feature no pooled run has (its steady speed differs): its own scatter
                sigma = float(np.median(pooled[key])) if key in pooled else max(block, se or 0.0)
            elif feat == "runup_peak_rpm":
                sigma = se
            else:
                sigma = se * factor.get(ch, 1.0)
            out[(r, regime, ch, feat)] = sigma
    # a perfectly quiet channel (quantised and constant) must not divide by zero
    largest: dict[tuple, float] = {}
    for (_, _, ch, feat), sigma in out.items():
        largest[ch, feat] = max(largest.get((ch, feat), 0.0), sigma)
    return {key: max(sigma, 1e-6 * largest[key[2], key[3]], 1e-15) for key, sigma in out.items()}
