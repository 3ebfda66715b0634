"""Time-domain front-end model: from a beacon's power density and direction to
the ADC codes the firmware core reads, each sample at its true time.

Chain (hardware/README.md, link_budget/README.md):

- beacon: square wave 0..2 P (50 % duty, average P), free-running clock with a
  frequency offset and a random-walk phase jitter;
- optics: power density phi [W/m^2] (normal to the beam, at the aperture) times
  aperture area, the projected-area factor cos(incidence), the filter's mismatch
  transmission and the housing's vignetting;
- PSD: spot position from tan(angle) f / (L/2) through the duo-lateral
  non-linearity (:func:`psd_ratio`), electrode currents I1,2 = Pd Rd (1 +- Xm)/2
  (Eqs. 6.1 - 6.3) plus ambient light (DC and mains flicker harmonics);
- stages: each electrode's chain is the real closed-loop transfer function of
  :mod:`link_budget.stages`. The beacon's response is the exact periodic steady
  state of the square wave through the chain's modes (closed form per pole), the
  flicker's the sum of its harmonics through H(j w);
- noise: every source of :func:`link_budget.stages.noise_densities`, white, through
  the same state space, propagated exactly between arbitrary sample times
  (x(t + h) = e^{A h} x(t) + w, Cov w = P - e^{A h} P e^{A^T h}), so aliasing of
  the broadband op-amp noise is exact; plus the beacon's own shot noise;
- ADC: op-amp rail clipping, ADC transition noise, quantisation and range.

Variant ``rie`` (the PSD's inter-electrode resistance, :mod:`link_budget.interelectrode`):
the stage-1 op-amp noise of a pair's two electrodes is carried by two shared
processes per pair, C (common, e_c = (e_a + e_b)/sqrt 2 through the op-amp's noise
gain) and D (difference, e_d = (e_a - e_b)/sqrt 2 through its noise gain and, as
the current -sqrt(2) e_d / R_ie, through the transimpedance, plus R_ie's Johnson
current); electrode a sees C + D and b sees C - D, exactly the circuit's
correlations (same state space, propagated over the pair's merged sample times).

Several beacons (:meth:`FrontEndModel.add_beacon`, :meth:`FrontEndModel.sample_beacons`):
the PSD is linear, so each beacon's square wave (own clock, frequency, phase,
jitter) adds its electrode currents; the shot noise is that of the total.

Filter states and the beacon clock carry over between calls; times must increase.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from link_budget.frontend import Ambient, Beacon, FrontEnd
from link_budget.stages import NOISE_SOURCES, Q_E, chain_ss, noise_densities

ArrayF = npt.NDArray[np.float64]


def psd_ratio(
    fe: FrontEnd, angle_x: npt.ArrayLike, angle_y: npt.ArrayLike, *, nonlinearity: bool = True
) -> tuple[ArrayF, ArrayF]:
    """Noiseless ratios (Xm, Ym) of the PSD for a beacon at sensor angles [rad].

    u, v = tan(angle) f / (L/2) (the nominal lens model); the duo-lateral edge
    effects compress the ratio toward the electrodes and bend it with the other
    axis: Xm = u (1 - c3 u^2 - c2 v^2). Smooth, odd, and monotonic in u for
    |u|, |v| <= 1 (validated in frontend.py), so invertible (:func:`psd_angles`).
    Outside the detector (|u| > 1) the spot is clipped at the edge.
    """
    k = fe.optics.focal_length_m / fe.detector_half_m
    u = np.clip(np.tan(np.asarray(angle_x, dtype=float)) * k, -1.0, 1.0)
    v = np.clip(np.tan(np.asarray(angle_y, dtype=float)) * k, -1.0, 1.0)
    if not nonlinearity:
        return u, v
    c3, c2 = fe.nonlinearity.edge_cubic, fe.nonlinearity.cross_quadratic
    return u * (1.0 - c3 * u * u - c2 * v * v), v * (1.0 - c3 * v * v - c2 * u * u)


def psd_angles(
    fe: FrontEnd, xm: npt.ArrayLike, ym: npt.ArrayLike, *, nonlinearity: bool = True
) -> tuple[ArrayF, ArrayF]:
    """Inverse of :func:`psd_ratio` (Newton on the 2x2 map): angles [rad]."""
    xm = np.asarray(xm, dtype=float)
    ym = np.asarray(ym, dtype=float)
    k = fe.optics.focal_length_m / fe.detector_half_m
    u, v = xm.copy(), ym.copy()
    if nonlinearity:
        c3, c2 = fe.nonlinearity.edge_cubic, fe.nonlinearity.cross_quadratic
        for _ in range(30):
            fx = u * (1 - c3 * u * u - c2 * v * v) - xm
            fy = v * (1 - c3 * v * v - c2 * u * u) - ym
            a11 = 1 - 3 * c3 * u * u - c2 * v * v
            a12 = -2 * c2 * u * v
            a22 = 1 - 3 * c3 * v * v - c2 * u * u
            det = a11 * a22 - a12 * a12
            du = (a22 * fx - a12 * fy) / det
            dv = (a11 * fy - a12 * fx) / det
            u, v = u - du, v - dv
            if np.all(np.abs(du) + np.abs(dv) < 1e-15):
                break
    return np.arctan(u / k), np.arctan(v / k)


def model_caltable(fe: FrontEnd, n: int = 65) -> bytes:
    """A calibration table (firmware format, :mod:`orvs.caltable`) of the model's
    own PSD: nodes on an n x n grid of ratios in [-1, 1]^2, each the angles
    [rad] whose ratios they are (:func:`psd_angles`), i.e. a perfect calibration
    of this model up to the core's bilinear interpolation (< 0.001 deg inside
    the housing FOV at n = 65). Stands in for orvs_cal's table where a test or
    bench needs calibrated angles from simulated windows."""
    from orvs.caltable import CalTable

    g = np.linspace(-1.0, 1.0, n)
    xm, ym = np.meshgrid(g, g)  # [j, i]: row = Ym, column = Xm
    ax, ay = psd_angles(fe, xm, ym)
    nodes = np.stack([ax, ay], axis=-1)
    return CalTable(n, n, -1.0, 1.0, -1.0, 1.0, fe.lens_fov_half_rad, nodes=nodes).to_bytes()


def optical_power_w(
    fe: FrontEnd, power_density_w_m2: float, angle_x: float, angle_y: float
) -> float:
    """Beacon power reaching the detector [W] (average of the square wave)."""
    tx, ty = math.tan(angle_x), math.tan(angle_y)
    cos_inc = 1.0 / math.sqrt(1.0 + tx * tx + ty * ty)
    o = fe.optics
    vig = 1.0
    for a in (angle_x, angle_y):
        t = (
            math.degrees(abs(a)) - (o.fov_half_housing_deg - o.vignetting_edge_deg / 2)
        ) / o.vignetting_edge_deg
        if t >= 1.0:
            vig = 0.0
        elif t > 0.0:
            vig *= 0.5 * (1.0 + math.cos(math.pi * t))
    return power_density_w_m2 * o.aperture_area_m2 * cos_inc * fe.filter.transmission * vig


@dataclass(frozen=True)
class _Modes:
    lam: npt.NDArray[np.complex128]  # eigenvalues of A [1/s]
    v: npt.NDArray[np.complex128]
    vinv: npt.NDArray[np.complex128]
    cm: npt.NDArray[np.complex128]  # C V: modal output rows (stage 2, stage 3)
    g: npt.NDArray[np.complex128]  # V^-1 B


def _modes(fe: FrontEnd) -> _Modes:
    """Modal form of the chain. A is balanced first (a diagonal power-of-two
    similarity T): the companion realisation spans poles from 1e3 to 4e7 rad/s
    and its eigenvectors are otherwise numerically singular. ``v`` and ``vinv``
    map balanced states to modes; cm and g include T."""
    import warnings

    from scipy import linalg

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ss = chain_ss(fe)
    ab, tb = linalg.matrix_balance(ss.a)
    lam, vb = linalg.eig(ab)
    vb = vb / np.linalg.norm(vb, axis=0)[None, :]
    vinv = linalg.inv(vb)
    tdiag = np.diag(tb)
    modes = _Modes(
        lam=lam,
        v=vb.astype(complex),
        vinv=vinv.astype(complex),
        cm=(ss.c * tdiag[None, :]) @ vb,
        g=vinv @ (ss.b / tdiag[:, None]),
    )
    if np.all(lam.imag == 0.0):
        # All poles real (RC stages, well-damped loops): real arithmetic is exact
        # and several times faster.
        return _Modes(
            *(  # type: ignore[arg-type]
                np.ascontiguousarray(np.real(x))
                for x in (modes.lam, modes.v, modes.vinv, modes.cm, modes.g)
            )
        )  # type: ignore[arg-type]
    return modes


class FrontEndModel:
    """Stateful simulator of the sensor front end (see the module docstring).

    ``sample(channels, t_ns, angle_x, angle_y, power_density_w_m2)`` has the
    signature of the firmware binding's sample_fn: ADC channels 1..8 and absolute
    sample times [ns] in, 16-bit ADC codes out.

    variant: ``"thesis"`` (noise densities that give the thesis's 300 uV at the
    stage-2 output) or ``"excess"`` (plus the fitted excess input current noise,
    noise.excess_current_a_rthz, that reproduces the thesis's measured 0.7 mW/m^2).
    beacon_freq_offset: beacon clock error, fraction of the nominal frequency.
    ambient: a name of frontend.ambients ("dark", "outdoor", "fluorescent") or an
    :class:`Ambient`. nonlinearity: apply the PSD edge effects. jitter: apply the
    beacon clock's phase random walk. noise: False gives the noiseless chain
    (ADC quantisation stays).
    """

    def __init__(
        self,
        frontend: FrontEnd,
        *,
        seed: int | None = None,
        variant: str = "thesis",
        beacon_freq_offset: float = 0.0,
        ambient: str | Ambient = "dark",
        nonlinearity: bool = True,
        jitter: bool = True,
        noise: bool = True,
        beacon_phase_rad: float | None = None,
    ) -> None:
        fe = frontend
        self.fe = fe
        # Per ADC input (index = input number, the board's [adc_channels] map):
        # electrode 0..3 = X1, X2, Y1, Y2, and output row 0 = stage 2, 1 = stage 3.
        self.channel_electrode = fe.channels.electrode
        self.channel_stage_row = (fe.channels.stage == 3).astype(np.int64)
        self.variant = variant
        self.nonlinearity = nonlinearity
        self.noise = noise
        self._rng = np.random.default_rng(seed)
        if isinstance(ambient, str):
            if ambient not in fe.ambients:
                from orvs.errors import OrvsError

                raise OrvsError(
                    f"ambient {ambient!r}: expected one of {sorted(fe.ambients)} (frontend [ambient.*])"
                )
            ambient = fe.ambients[ambient]
        self.ambient = ambient
        self.f_beacon = fe.beacon_modulation.frequency_hz * (1.0 + beacon_freq_offset)
        self._phase0 = (
            float(self._rng.uniform(0, 2 * math.pi))
            if beacon_phase_rad is None
            else beacon_phase_rad
        )
        self._jitter = fe.beacon_clock.phase_jitter_rad_per_rts if jitter else 0.0
        self._phase_walk = 0.0
        self._t_call_ns: int | None = None

        m = _modes(fe)
        self._m = m
        n = len(m.lam)
        self._n = n
        # Square-wave steady state per mode: y = sgn * (r / p) (-1 + 2 e^{p tau} / (1 + e^{p T/2}))
        half = 0.5 / self.f_beacon
        self._half_s = half
        r = m.cm * m.g[:, 0][None, :]  # residues of photocurrent -> outputs, (2, n)
        self._sq_coef = r / m.lam[None, :]
        self._sq_den = 1.0 + np.exp(m.lam * half)
        # Flicker harmonics through H(j w) = sum r / (j w - p)
        depth = np.asarray(ambient.flicker_depth, dtype=float)
        self._flk_w = 2 * math.pi * ambient.flicker_hz * np.arange(1, len(depth) + 1)
        h = (r[:, None, :] / (1j * self._flk_w[None, :, None] - m.lam[None, None, :])).sum(axis=2)
        self._flk_amp = ambient.photocurrent_a * depth[None, :] * np.abs(h)  # (2, K) [V]
        self._flk_ph = np.angle(h) + self._rng.uniform(0, 2 * math.pi, len(depth))[None, :]
        # each electrode's share of the background (mean 1): where its centroid falls
        cx, cy = ambient.centroid_x, ambient.centroid_y
        self._amb_share = np.array([1 + cx, 1 - cx, 1 + cy, 1 - cy])

        # Noise: block-diagonal modes [base process | unit shot process of the
        # electrode's photocurrent]. Stationary modal covariance in closed form:
        # P_ij = -(G W G^H)_ij / (l_i + conj(l_j)).
        dens = noise_densities(fe, variant=variant, photocurrent_a=ambient.photocurrent_a)
        if variant == "rie":
            # the stage-1 op-amps' e_n moves to the pair processes (C +- D)
            dens = {**dens, "e_n1": 0.0}
        w = np.array([0.0] + [dens[k] ** 2 / 2.0 for k in NOISE_SOURCES])  # two-sided
        q_base = (m.g * w[None, :]) @ m.g.conj().T
        gi = m.g[:, 1:2]  # i_in path, unit two-sided density 1/2 per unit one-sided
        q_shot = 0.5 * (gi @ gi.conj().T)
        lam2 = np.concatenate([m.lam, m.lam])
        dt = m.lam.dtype
        q = np.zeros((2 * n, 2 * n), dtype=dt)
        q[:n, :n] = q_base
        q[n:, n:] = q_shot
        self._lam2 = lam2
        self._p_modal = -q / (lam2[:, None] + lam2.conj()[None, :])
        v2 = np.zeros((2 * n, 2 * n), dtype=dt)
        v2[:n, :n] = m.v
        v2[n:, n:] = m.v
        self._v2 = v2
        self._v2inv = np.linalg.inv(v2)
        self._cm2 = np.concatenate([m.cm, m.cm], axis=1)  # (2, 2n); shot half scaled later
        self._xi = np.zeros((4, 2 * n), dtype=dt)
        self._t_last = np.full(4, -1, dtype=np.int64)
        self._m_cache: OrderedDict[int, npt.NDArray[np.complex128]] = OrderedDict()
        self._m_stat: npt.NDArray[np.complex128] | None = None
        self._last_t = np.iinfo(np.int64).min
        self._pair: _PairNoise | None = _PairNoise(fe, m) if variant == "rie" else None
        self._extra_clocks: list[_Clock] = []
        fs = 1 << int(fe.adc.bits)
        self._lsb_per_v = fs / fe.adc.reference_v
        self._code_max = fs - 1
        self._v_lo = fe.opamp.output_margin_v
        self._v_hi = fe.adc.analog_supply_v - fe.opamp.output_margin_v
        self._mid = fe.adc.midscale_bias_v

    # ---- deterministic parts -------------------------------------------------
    def psd_ratio(self, angle_x: npt.ArrayLike, angle_y: npt.ArrayLike) -> tuple[ArrayF, ArrayF]:
        """Noiseless (Xm, Ym) for sensor angles [rad] (see module function)."""
        return psd_ratio(self.fe, angle_x, angle_y, nonlinearity=self.nonlinearity)

    def electrode_currents(
        self, angle_x: float, angle_y: float, power_density_w_m2: float
    ) -> ArrayF:
        """Average beacon photocurrent of electrodes X1, X2, Y1, Y2 [A]."""
        xm, ym = self.psd_ratio(angle_x, angle_y)
        ipd = optical_power_w(self.fe, power_density_w_m2, angle_x, angle_y) * (
            self.fe.detector.responsivity_a_per_w
        )
        xm_f, ym_f = float(xm), float(ym)
        return np.array(
            [ipd * (1 + xm_f) / 2, ipd * (1 - xm_f) / 2, ipd * (1 + ym_f) / 2, ipd * (1 - ym_f) / 2]
        )

    def beacon_cycles(self, t_ns: npt.NDArray[np.int64]) -> ArrayF:
        """Beacon clock phase in cycles at absolute times [ns]."""
        return (t_ns.astype(np.float64) * 1e-9) * self.f_beacon + (
            self._phase0 + self._phase_walk
        ) / (2 * math.pi)

    def square_response(self, t_ns: npt.NDArray[np.int64], row: npt.NDArray[np.int64]) -> ArrayF:
        """Steady-state output [V per A of average photocurrent] of the square-wave
        photocurrent at stage row (0 = stage 2, 1 = stage 3)."""
        cyc = self.beacon_cycles(t_ns)
        frac = cyc - np.floor(cyc)
        high = frac < 0.5
        sgn = np.where(high, 1.0, -1.0)
        tau = np.where(high, frac, frac - 0.5) / self.f_beacon
        e = np.exp(tau[:, None] * self._m.lam[None, :])
        y = (self._sq_coef[row] * (-1.0 + 2.0 * e / self._sq_den[None, :])).sum(axis=1).real
        return sgn * y

    def mean_volts(
        self,
        channels: npt.ArrayLike,
        t_ns: npt.ArrayLike,
        angle_x: float,
        angle_y: float,
        power_density_w_m2: float,
    ) -> ArrayF:
        """Noiseless stage outputs [V, relative to the mid-scale bias] at the
        samples, before clipping and quantisation (beacon + flicker)."""
        ch = np.asarray(channels).astype(np.int64)
        t = np.asarray(t_ns).astype(np.int64)
        row = self.channel_stage_row[ch]
        i_e = self.electrode_currents(angle_x, angle_y, power_density_w_m2)
        v = i_e[self.channel_electrode[ch]] * self.square_response(t, row)
        if self._flk_w.size:
            ts = t.astype(np.float64) * 1e-9
            v += self._amb_share[self.channel_electrode[ch]] * (
                self._flk_amp[row] * np.cos(ts[:, None] * self._flk_w[None, :] + self._flk_ph[row])
            ).sum(axis=1)
        return v

    def noise_cov_v2(
        self,
        channels: npt.ArrayLike,
        t_ns: npt.ArrayLike,
        angle_x: float,
        angle_y: float,
        power_density_w_m2: float,
    ) -> ArrayF:
        """Covariance [V^2] of the analog noise at the samples (the model's noise
        process exactly: Cov(y_i, y_j) = c_i e^{L (t_i - t_j)} P c_j^H for t_i >= t_j,
        zero between electrodes). Excludes the ADC's own noise and quantisation."""
        ch = np.asarray(channels).astype(np.int64)
        t = np.asarray(t_ns).astype(np.int64)
        n = self._n
        elec = self.channel_electrode[ch]
        shot = np.sqrt(
            2 * Q_E * np.maximum(self.electrode_currents(angle_x, angle_y, power_density_w_m2), 0.0)
        )
        cm = self._cm2[self.channel_stage_row[ch]].copy()
        cm[:, n:] *= shot[elec][:, None]
        dt = (t[:, None] - t[None, :]) * 1e-9
        later = dt >= 0
        # e^{L |dt|} applied on the later sample's side
        e = np.exp(self._lam2[None, None, :] * np.abs(dt)[:, :, None])
        cp = cm @ self._p_modal  # (k, 2n): c_i P
        pc = self._p_modal @ cm.conj().T  # (2n, k): P c_j^H
        a = np.einsum("in,ijn,nj->ij", cm, e, pc)  # c_i e P c_j^H  (i later)
        b = np.einsum("in,ijn,jn->ij", cp, e.conj(), cm.conj())  # c_i P e^H c_j^H (j later)
        cov = np.where(later, a, b).real
        cov[elec[:, None] != elec[None, :]] = 0.0
        if self._pair is not None:
            cov += self._pair.cov(elec, self.channel_stage_row[ch], t)
        return 0.5 * (cov + cov.T)

    # ---- noise ---------------------------------------------------------------
    def _noise_map(self, h_ns: int) -> npt.NDArray[np.complex128]:
        """M with eta = M z (z ~ N(0, I) real): the modal innovation over h_ns."""
        if h_ns <= 0:
            raise ValueError("sample times must increase")
        hit = self._m_cache.get(h_ns)
        if hit is not None:
            self._m_cache.move_to_end(h_ns)
            return hit
        phi = np.exp(self._lam2 * (h_ns * 1e-9))
        qd = self._p_modal - phi[:, None] * self._p_modal * phi.conj()[None, :]
        mm = self._sqrt_modal(qd)
        self._m_cache[h_ns] = mm
        if len(self._m_cache) > 64:
            self._m_cache.popitem(last=False)
        return mm

    def _sqrt_modal(self, q_modal: npt.NDArray[np.complex128]) -> npt.NDArray[np.complex128]:
        qx = (self._v2 @ q_modal @ self._v2.conj().T).real
        qx = 0.5 * (qx + qx.T)
        s, u = np.linalg.eigh(qx)
        lx = u * np.sqrt(np.clip(s, 0.0, None))[None, :]
        return self._v2inv @ lx

    def _stationary_map(self) -> npt.NDArray[np.complex128]:
        if self._m_stat is None:
            self._m_stat = self._sqrt_modal(self._p_modal)
        return self._m_stat

    def _noise_states(self, e: int, t: npt.NDArray[np.int64]) -> npt.NDArray[np.complex128]:
        """Modal noise states of electrode e at its sorted sample times t, (m, 2n)."""
        k = len(t)
        nn = 2 * self._n
        z = self._rng.standard_normal((k, nn))
        xi = np.empty((k, nn), dtype=self._xi.dtype)
        if self._t_last[e] < 0:
            xi[0] = self._stationary_map() @ z[0]
        else:
            h0 = int(t[0] - self._t_last[e])
            xi[0] = np.exp(self._lam2 * (h0 * 1e-9)) * self._xi[e] + self._noise_map(h0) @ z[0]
        if k > 1:
            d = np.diff(t)
            if np.all(d == d[0]):
                h = int(d[0])
                eta = z[1:] @ self._noise_map(h).T
                lam_h = np.exp(self._lam2 * (h * 1e-9))
                self._recurse(xi, eta, lam_h)
            else:
                for i in range(1, k):
                    h = int(d[i - 1])
                    lam_h = np.exp(self._lam2 * (h * 1e-9))
                    xi[i] = lam_h * xi[i - 1] + self._noise_map(h) @ z[i]
        self._xi[e] = xi[-1]
        self._t_last[e] = int(t[-1])
        return xi

    @staticmethod
    def _recurse(
        xi: npt.NDArray[np.complex128],
        eta: npt.NDArray[np.complex128],
        lam_h: npt.NDArray[np.complex128],
    ) -> None:
        """xi[i] = lam_h * xi[i-1] + eta[i-1] for i >= 1, every mode at once, by a
        log-step (Hillis-Steele) scan: only multiplications by |lam|^d <= 1, so it
        is stable, and ~log2(n) vector operations instead of a Python loop."""
        x = eta.copy()
        x[0] += lam_h * xi[0]
        p = lam_h.copy()
        d = 1
        k = x.shape[0]
        while d < k:
            x[d:] = x[d:] + p * x[:-d]
            p = p * p
            d *= 2
        xi[1:] = x

    # ---- the sample_fn -------------------------------------------------------
    def sample(
        self,
        channels: npt.NDArray[np.uint8],
        t_ns: npt.NDArray[np.int64],
        angle_x: float,
        angle_y: float,
        power_density_w_m2: float,
    ) -> npt.NDArray[np.uint16]:
        """ADC codes of ``channels`` (ADC inputs 1..n of the board's channel map) sampled at absolute times ``t_ns`` [ns].

        angle_x, angle_y: beacon direction in the sensor frame [rad];
        power_density_w_m2: beacon power density at the aperture, before the
        filter [W/m^2]. Times must increase from call to call.
        """
        return self.sample_beacons(
            channels, t_ns, [BeaconInView(0, angle_x, angle_y, power_density_w_m2)]
        )

    def add_beacon(self, frequency_hz: float, *, phase_rad: float | None = None) -> int:
        """Register another beacon's free-running clock (square wave at
        ``frequency_hz`` [Hz], drift included by the caller; random phase unless
        given; the board file's random-walk jitter); returns its index for
        :meth:`sample_beacons` (0 is the model's own beacon)."""
        if not (math.isfinite(frequency_hz) and frequency_hz > 0):
            raise ValueError(f"frequency_hz must be > 0 Hz, got {frequency_hz}")
        ph = float(self._rng.uniform(0, 2 * math.pi)) if phase_rad is None else phase_rad
        self._extra_clocks.append(
            _Clock(frequency_hz, ph, np.asarray(1.0 + np.exp(self._m.lam * (0.5 / frequency_hz))))
        )
        return len(self._extra_clocks)

    def beacon_phase_cycles(self, k: int, t_ns: npt.NDArray[np.int64]) -> ArrayF:
        """Clock phase [cycles] of beacon k (0 = own) at absolute times [ns]."""
        if k == 0:
            return self.beacon_cycles(t_ns)
        c = self._extra_clocks[k - 1]
        return (t_ns.astype(np.float64) * 1e-9) * c.f_hz + (c.phase0 + c.walk) / (2 * math.pi)

    def beacon_frequency_hz(self, k: int) -> float:
        return self.f_beacon if k == 0 else self._extra_clocks[k - 1].f_hz

    def _square_k(self, k: int, t: npt.NDArray[np.int64], row: npt.NDArray[np.int64]) -> ArrayF:
        if k == 0:
            return self.square_response(t, row)
        c = self._extra_clocks[k - 1]
        cyc = self.beacon_phase_cycles(k, t)
        frac = cyc - np.floor(cyc)
        high = frac < 0.5
        tau = np.where(high, frac, frac - 0.5) / c.f_hz
        e = np.exp(tau[:, None] * self._m.lam[None, :])
        y = (self._sq_coef[row] * (-1.0 + 2.0 * e / c.sq_den[None, :])).sum(axis=1).real
        return np.where(high, 1.0, -1.0) * y

    def sample_beacons(
        self,
        channels: npt.NDArray[np.uint8],
        t_ns: npt.NDArray[np.int64],
        beacons: list[BeaconInView],
    ) -> npt.NDArray[np.uint16]:
        """ADC codes with several beacons in view (each a :class:`BeaconInView`
        naming a clock of :meth:`add_beacon`, its direction [rad] and power
        density [W/m^2]); the ambient and the noise once. ``sample`` is the case
        of the model's own beacon alone."""
        ch = np.asarray(channels).astype(np.int64)
        t = np.asarray(t_ns).astype(np.int64)
        if ch.shape != t.shape:
            raise ValueError("channels and t_ns must have the same shape")
        if ch.size == 0:
            return np.zeros(0, dtype=np.uint16)
        n_in = self.fe.channels.n
        if np.any((ch < 1) | (ch > n_in)):
            raise ValueError(f"channels must be ADC inputs 1..{n_in}")
        if t[0] <= self._last_t or np.any(np.diff(t) <= 0):
            raise ValueError("sample times must increase (within and across calls)")
        for b in beacons:
            if not math.isfinite(b.power_density_w_m2) or b.power_density_w_m2 < 0:
                raise ValueError(
                    f"power_density_w_m2 must be >= 0 W/m^2, got {b.power_density_w_m2}"
                )
            if not (math.isfinite(b.angle_x) and math.isfinite(b.angle_y)):
                raise ValueError(f"angles must be finite [rad], got {b.angle_x}, {b.angle_y}")
            if not 0 <= b.clock <= len(self._extra_clocks):
                raise ValueError(f"beacon clock {b.clock}: not registered (add_beacon)")
        self._advance_clock(int(t[0]))
        self._last_t = int(t[-1])
        elec = self.channel_electrode[ch]
        row = self.channel_stage_row[ch]
        v = np.zeros(t.shape, dtype=float)
        i_e = np.zeros(4)
        for b in beacons:
            i_b = self.electrode_currents(b.angle_x, b.angle_y, b.power_density_w_m2)
            v += i_b[elec] * self._square_k(b.clock, t, row)
            i_e = i_e + i_b
        if self._flk_w.size:
            ts = t.astype(np.float64) * 1e-9
            v += self._amb_share[elec] * (
                self._flk_amp[row] * np.cos(ts[:, None] * self._flk_w[None, :] + self._flk_ph[row])
            ).sum(axis=1)
        if self.noise:
            shot = np.sqrt(2 * Q_E * np.maximum(i_e, 0.0))
            if not self._noise_round_robin(ch, t, elec, row, shot, v):
                self._noise_general(t, elec, row, shot, v)
            if self._pair is not None:
                v += self._pair.sample(elec, row, t, self._rng)
        vout = np.clip(self._mid + v, self._v_lo, self._v_hi)
        codes = vout * self._lsb_per_v
        if self.noise and self.fe.adc.input_noise_lsb_rms > 0:
            codes = codes + self._rng.standard_normal(codes.shape) * self.fe.adc.input_noise_lsb_rms
        return np.clip(np.floor(codes), 0, self._code_max).astype(np.uint16)

    def _noise_general(
        self,
        t: npt.NDArray[np.int64],
        elec: npt.NDArray[np.int64],
        row: npt.NDArray[np.int64],
        shot: ArrayF,
        v: ArrayF,
    ) -> None:
        n = self._n
        for e in np.unique(elec):
            sel = np.flatnonzero(elec == e)
            xi = self._noise_states(int(e), t[sel])
            cm = self._cm2[row[sel]]
            base = (cm[:, :n] * xi[:, :n]).sum(axis=1).real
            sh = (cm[:, n:] * xi[:, n:]).sum(axis=1).real
            v[sel] += base + shot[e] * sh

    def _noise_round_robin(
        self,
        ch: npt.NDArray[np.int64],
        t: npt.NDArray[np.int64],
        elec: npt.NDArray[np.int64],
        row: npt.NDArray[np.int64],
        shot: ArrayF,
        v: ArrayF,
    ) -> bool:
        """Fast path for what every plan asks: channels converted round-robin at a
        constant period, each electrode once per turn. All electrodes then step
        by the same h and are propagated together. False if the request is not of
        that shape."""
        nch = int(np.unique(ch).size)
        k = ch.size // nch
        if nch == 0 or k < 2 or k * nch != ch.size:
            return False
        grid = ch.reshape(k, nch)
        if not np.all(grid == grid[0]) or np.unique(elec[:nch]).size != nch:
            return False
        d = np.diff(t)
        if not np.all(d == d[0]):
            return False
        n = self._n
        nn = 2 * n
        es = elec[:nch]
        tt = t.reshape(k, nch).T  # (nch, k)
        h = int(d[0]) * nch
        z = self._rng.standard_normal((nch, k, nn))
        xi = np.empty((nch, k, nn), dtype=self._xi.dtype)
        for j, e in enumerate(es):
            if self._t_last[e] < 0:
                xi[j, 0] = self._stationary_map() @ z[j, 0]
            else:
                h0 = int(tt[j, 0] - self._t_last[e])
                xi[j, 0] = (
                    np.exp(self._lam2 * (h0 * 1e-9)) * self._xi[e] + self._noise_map(h0) @ z[j, 0]
                )
        eta = z[:, 1:] @ self._noise_map(h).T
        lam_h = np.exp(self._lam2 * (h * 1e-9))
        x = eta
        x[:, 0] += lam_h * xi[:, 0]
        p = lam_h.copy()
        step = 1
        while step < k - 1:
            x[:, step:] = x[:, step:] + p * x[:, :-step]
            p = p * p
            step *= 2
        xi[:, 1:] = x
        self._xi[es] = xi[:, -1]
        self._t_last[es] = tt[:, -1]
        cm = self._cm2[row[:nch]]  # (nch, 2n)
        base = np.einsum("jn,jkn->jk", cm[:, :n], xi[..., :n]).real
        sh = np.einsum("jn,jkn->jk", cm[:, n:], xi[..., n:]).real
        vv = v.reshape(k, nch)
        vv += (base + shot[es][:, None] * sh).T
        return True

    def _advance_clock(self, t0_ns: int) -> None:
        if self._t_call_ns is not None and self._jitter > 0:
            dt = (t0_ns - self._t_call_ns) * 1e-9
            self._phase_walk += (
                self._jitter * math.sqrt(max(dt, 0.0)) * float(self._rng.standard_normal())
            )
            for c in self._extra_clocks:
                c.walk += (
                    self._jitter * math.sqrt(max(dt, 0.0)) * float(self._rng.standard_normal())
                )
        self._t_call_ns = t0_ns

    def sample_fn(
        self, angle_x: float, angle_y: float, power_density_w_m2: float
    ) -> Callable[[npt.NDArray[np.uint8], npt.NDArray[np.int64]], npt.NDArray[np.uint16]]:
        """The core binding's sample_fn for a fixed beacon direction [rad] and power
        density [W/m^2]: ``core.acquire(model.sample_fn(ax, ay, phi), t0_ns)``."""
        return lambda ch, t: self.sample(ch, t, angle_x, angle_y, power_density_w_m2)

    def beacon_sample_fn(
        self, beacon: Beacon, range_m: float, angle_x: float, angle_y: float
    ) -> Callable[[npt.NDArray[np.uint8], npt.NDArray[np.int64]], npt.NDArray[np.uint16]]:
        """sample_fn for a beacon preset at a range [m] (Eq. 6.10) and direction [rad]."""
        from link_budget.analytic import power_density

        return self.sample_fn(angle_x, angle_y, float(power_density(beacon, range_m)))

    def __call__(self, *args: Any) -> npt.NDArray[np.uint16]:
        return self.sample(*args)


@dataclass(frozen=True)
class BeaconInView:
    """One beacon's contribution to a sample request: its clock (0 = the model's
    own, else :meth:`FrontEndModel.add_beacon`'s index), direction in the sensor
    frame [rad] and power density at the aperture before the filter [W/m^2]."""

    clock: int
    angle_x: float
    angle_y: float
    power_density_w_m2: float


@dataclass
class _Clock:
    f_hz: float
    phase0: float
    sq_den: npt.NDArray[Any]
    walk: float = 0.0


# electrodes (X1, X2, Y1, Y2 = 0..3) of each pair; the first is "a" (C + D)
_PAIR_OF = np.array([0, 0, 1, 1])
_PAIR_SIGN = np.array([1.0, -1.0, 1.0, -1.0])


class _PairNoise:
    """The stage-1 op-amp noise of each pair with R_ie between its summing nodes,
    as two shared processes per pair (module docstring): modal states [C | D],
    C driven by e_c, D by e_d and R_ie's Johnson current; electrode a = C + D,
    b = C - D. Each pair's state carries over between calls like the electrodes'."""

    def __init__(self, fe: FrontEnd, m: _Modes) -> None:
        from link_budget.stages import K_B

        r = fe.detector.interelectrode_resistance_ohm
        en = fe.opamp.voltage_noise_v_rthz
        four_kt = 4 * K_B * fe.noise.temperature_k
        n = len(m.lam)
        self._n = n
        g_i, g_e = m.g[:, 1], m.g[:, 2]  # current (= photocurrent/i_in) and e_n1 columns
        g_c = g_e / math.sqrt(2.0)
        g_d1 = g_e / math.sqrt(2.0) - math.sqrt(2.0) * g_i / r
        # two-sided densities (one-sided / 2), as FrontEndModel's
        q_c = np.outer(g_c, g_c.conj()) * en * en / 2
        q_d = (
            np.outer(g_d1, g_d1.conj()) * en * en / 2 + np.outer(g_i, g_i.conj()) * four_kt / r / 2
        )
        lam2 = np.concatenate([m.lam, m.lam])
        dt = m.lam.dtype
        q = np.zeros((2 * n, 2 * n), dtype=dt)
        q[:n, :n] = q_c
        q[n:, n:] = q_d
        self.lam = lam2
        self.p = -q / (lam2[:, None] + lam2.conj()[None, :])
        v2 = np.zeros((2 * n, 2 * n), dtype=dt)
        v2[:n, :n] = m.v
        v2[n:, n:] = m.v
        self._v2 = v2
        self._v2inv = np.linalg.inv(v2)
        self._cm = m.cm  # (2 rows, n)
        self._xi = np.zeros((2, 2 * n), dtype=dt)
        self._t_last = np.full(2, -1, dtype=np.int64)
        self._cache: dict[int, npt.NDArray[Any]] = {}
        self._stat: npt.NDArray[Any] | None = None

    def _rows(self, elec: npt.NDArray[np.int64], row: npt.NDArray[np.int64]) -> npt.NDArray[Any]:
        c = self._cm[row]
        return np.concatenate([c, _PAIR_SIGN[elec][:, None] * c], axis=1)

    def _sqrt(self, q_modal: npt.NDArray[Any]) -> npt.NDArray[Any]:
        qx = (self._v2 @ q_modal @ self._v2.conj().T).real
        qx = 0.5 * (qx + qx.T)
        s, u = np.linalg.eigh(qx)
        return self._v2inv @ (u * np.sqrt(np.clip(s, 0.0, None))[None, :])

    def _map(self, h_ns: int) -> npt.NDArray[Any]:
        hit = self._cache.get(h_ns)
        if hit is None:
            phi = np.exp(self.lam * (h_ns * 1e-9))
            hit = self._sqrt(self.p - phi[:, None] * self.p * phi.conj()[None, :])
            if len(self._cache) > 64:
                self._cache.clear()
            self._cache[h_ns] = hit
        return hit

    def sample(
        self,
        elec: npt.NDArray[np.int64],
        row: npt.NDArray[np.int64],
        t: npt.NDArray[np.int64],
        rng: np.random.Generator,
    ) -> ArrayF:
        """The pair processes' contribution [V] at each sample (times increasing)."""
        out = np.zeros(t.shape)
        nn = 2 * self._n
        for pr in (0, 1):
            sel = np.flatnonzero(_PAIR_OF[elec] == pr)
            if sel.size == 0:
                continue
            ts = t[sel]
            k = ts.size
            z = rng.standard_normal((k, nn))
            xi = np.empty((k, nn), dtype=self._xi.dtype)
            if self._t_last[pr] < 0:
                if self._stat is None:
                    self._stat = self._sqrt(self.p)
                xi[0] = self._stat @ z[0]
            else:
                h0 = int(ts[0] - self._t_last[pr])
                xi[0] = np.exp(self.lam * (h0 * 1e-9)) * self._xi[pr] + self._map(h0) @ z[0]
            if k > 1:
                h = np.diff(ts)
                a = np.exp(self.lam[None, :] * (h[:, None] * 1e-9))
                b = np.empty((k - 1, nn), dtype=xi.dtype)
                for hv in np.unique(h):
                    idx = np.flatnonzero(h == hv)
                    b[idx] = z[1 + idx] @ self._map(int(hv)).T
                b[0] += a[0] * xi[0]
                # x[i] = a[i] x[i-1] + b[i]: log-step scan (|a| <= 1, stable)
                d = 1
                while d < k - 1:
                    b[d:] = b[d:] + a[d:] * b[:-d]
                    a[d:] = a[d:] * a[:-d]
                    d *= 2
                xi[1:] = b
            self._xi[pr] = xi[-1]
            self._t_last[pr] = int(ts[-1])
            out[sel] = (self._rows(elec[sel], row[sel]) * xi).sum(axis=1).real
        return out

    def cov(
        self, elec: npt.NDArray[np.int64], row: npt.NDArray[np.int64], t: npt.NDArray[np.int64]
    ) -> ArrayF:
        """Covariance [V^2] the pair processes add between samples (within a pair,
        across its two electrodes too; zero between pairs)."""
        cm = self._rows(elec, row)
        dt = (t[:, None] - t[None, :]) * 1e-9
        e = np.exp(self.lam[None, None, :] * np.abs(dt)[:, :, None])
        cp = cm @ self.p
        pc = self.p @ cm.conj().T
        a = np.einsum("in,ijn,nj->ij", cm, e, pc)
        b = np.einsum("in,ijn,jn->ij", cp, e.conj(), cm.conj())
        cov = np.where(dt >= 0, a, b).real
        pr = _PAIR_OF[elec]
        cov[pr[:, None] != pr[None, :]] = 0.0
        return cov
