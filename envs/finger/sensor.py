"""The 2x2 MEMS tactile array's signal model (paper section 2.2.2, docs/design.md#mems-signal).

It reads a :class:`~tactile_rl.envs.finger.physics.PhysicsTrace` (the physics never sees the sensor)
and turns it into 16 channels at 380 Hz, as a stream: filters and noise processes carry
their state from one window to the next.

1. Mechanics at ``oversampling x 380 Hz`` (4560 Hz: the trace is linearly interpolated):
   each sensor's normal load and its two shear loads (:mod:`tactile_rl.envs.finger.skin` spreads the
   pad's force over the contact patch), modulated by the skin-filtered surface height under
   the sensor's pin at its current position, so sliding at speed v over a period lambda gives
   a line at v / lambda; a small micro-slip noise grows with load and sliding speed.
2. Anti-aliasing: a 241-tap FIR low-pass at 160 Hz, evaluated only at every 12th sample
   (decimation to 380 Hz).
3. The piezoresistors: sensor s has four, on the arms of its cross (+along, -along, +across,
   -across); channel ``4 s + arm``. All four see the normal load with the same sign, the two
   arms of a shear direction see it with opposite signs.
4. Imperfections (:class:`MemsImperfections`): per-channel gain and offset, slow drift,
   50 Hz mains hum (and its 150 Hz harmonic), white noise, a few channels worse than the
   others, 24-bit quantisation of the ADS1258's range. Output in millivolts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import signal

from tactile_rl.envs.finger.physics import PhysicsTrace
from tactile_rl.envs.finger.skin import MemsArrayGeometry, sensor_load_weights, skin_texture
from tactile_rl.envs.finger.surfaces import Surface

FloatArray = NDArray[np.float64]
N_CHANNELS = 16
SAMPLE_RATE_HZ = 380.0
ARM_SIGNS = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
"""[arm, (along, across)]: each arm's sign for the two shear directions."""


@dataclass(frozen=True)
class MemsResponse:
    """How strongly the piezoresistors respond to load and texture."""

    normal_mv_per_n: float = 1.0
    """Bridge output per newton of normal load on a sensor."""
    shear_mv_per_n: float = 2.0
    """Bridge output per newton of shear load along an arm."""
    texture_per_100um: float = 0.2
    """Relative change of a sensor's load per 100 um of skin-filtered height under it."""
    slope_shear: float = 0.3
    """Shear per unit load per unit slope of the skin-filtered height."""
    slip_noise: float = 0.01
    """Micro-slip noise (rms, relative to load) at 20 mm/s of sliding."""
    oversampling: int = 12
    """Internal rate as a multiple of 380 Hz; it must be 4x the physics rate's multiple."""


@dataclass(frozen=True)
class MemsImperfections:
    """The defects of a real array and its acquisition (units: mV, s)."""

    gain_spread: float = 0.2
    """Log-normal sigma of the per-channel gain."""
    offset_mv: float = 20.0
    """Half-range of the uniform per-channel offset."""
    drift_mv: float = 0.3
    """Stationary rms of each channel's slow drift (Ornstein-Uhlenbeck)."""
    drift_time_s: float = 20.0
    """Correlation time of the drift."""
    hum_mv: float = 0.004
    """Amplitude of the 50 Hz mains hum (0.3 of it again at 150 Hz)."""
    noise_mv: float = 0.002
    """Rms white noise of a good channel."""
    bad_channels: tuple[int, ...] = (2, 7, 9, 13)
    """Channels worse than the others, each in its own way (cycled): weak (skin stuck in
    the sensor: gain x 0.15), noisy (noise x 12), humming (hum x 30), erratic (drift x 20,
    noise x 4)."""
    full_scale_mv: float = 2500.0
    """ADC input range is +-full_scale."""
    bits: int = 24
    """ADC resolution."""
    device_seed: int = 2012
    """Seed of this device's gains, offsets and hum phases (one physical array)."""

    def __post_init__(self) -> None:
        bad = [c for c in self.bad_channels if not 0 <= c < N_CHANNELS]
        if bad:
            raise ValueError(f"bad_channels must lie in [0, {N_CHANNELS}), got {bad}")


_BAD_KINDS = ("weak", "noisy", "humming", "erratic")


class MemsSensor:
    """Streams the 16 MEMS channels from physics traces of one surface.

    Args:
        surface: the surface under the finger (its height profile).
        geometry: the array and skin geometry.
        response: sensitivities.
        imperfections: the device's defects.
        seed: seed of the noise stream (re-seed with :meth:`reset_stream`).
    """

    def __init__(self, surface: Surface, geometry: MemsArrayGeometry | None = None,
                 response: MemsResponse | None = None,
                 imperfections: MemsImperfections | None = None, seed: int = 0) -> None:
        self.geometry = geometry if geometry is not None else MemsArrayGeometry()
        self.response = response if response is not None else MemsResponse()
        self.imperfections = imperfections if imperfections is not None else MemsImperfections()
        self.surface = surface
        self.texture = skin_texture(surface, self.geometry)
        self.internal_rate_hz = SAMPLE_RATE_HZ * self.response.oversampling
        self.fir = signal.firwin(241, 160.0, fs=self.internal_rate_hz)
        self._device(self.imperfections)
        self.dead_channels: tuple[int, ...] = ()
        self.rng = np.random.default_rng(seed)
        self.reset_stream(seed)

    def _device(self, imp: MemsImperfections) -> None:
        rng = np.random.default_rng(imp.device_seed)
        self.gain = np.exp(imp.gain_spread * rng.standard_normal(N_CHANNELS))  # [16]
        self.offset_mv = rng.uniform(-imp.offset_mv, imp.offset_mv, N_CHANNELS)
        self.hum_phase = rng.uniform(0, 2 * np.pi, (2, N_CHANNELS))
        self.noise_mv = np.full(N_CHANNELS, imp.noise_mv)
        self.hum_mv = imp.hum_mv * rng.uniform(0.5, 1.5, N_CHANNELS)
        self.drift_mv = np.full(N_CHANNELS, imp.drift_mv)
        for i, channel in enumerate(imp.bad_channels):
            kind = _BAD_KINDS[i % len(_BAD_KINDS)]
            if kind == "weak":
                self.gain[channel] *= 0.15
            elif kind == "noisy":
                self.noise_mv[channel] *= 12.0
            elif kind == "humming":
                self.hum_mv[channel] *= 30.0
            else:
                self.drift_mv[channel] *= 20.0
                self.noise_mv[channel] *= 4.0

    def reset_stream(self, seed: int | None = None) -> None:
        """Start a new stream: clear filter history and draw a new drift state."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self._history: FloatArray | None = None  # [12, 240] mechanical signals
        self._last: dict[str, FloatArray] | None = None
        self._phase = 0  # internal samples since the last output sample, mod oversampling
        self._n_out = 0  # output samples so far (the hum's time base)
        self._drift = self.drift_mv * self.rng.standard_normal(N_CHANNELS)

    # ---- 1. mechanics at the internal rate -------------------------------------------------
    def _interpolate(self, trace: PhysicsTrace, up: int) -> dict[str, FloatArray]:
        fields = {
            "normal": trace.pad_normal_n, "shear": trace.pad_force_n[:, :2] * -1.0,
            "contact": trace.pad_pos_m, "bone": np.maximum(
                trace.distal_normal_n - trace.pad_normal_n, 0.0),
            "pos": trace.mems_pos_m, "axis": trace.mems_axis,
        }
        # Keep the contact point where it last was when the pad lifts off (weight 0 anyway).
        out = {}
        for name, value in fields.items():
            prev = self._last[name] if self._last is not None else value[:1]
            both = np.concatenate([prev, value], axis=0)
            frac = np.arange(1, up + 1) / up  # [up]
            lo, hi = both[:-1], both[1:]
            shape = (-1, *value.shape[1:])
            if value.ndim == 1:
                fine = lo[:, None] + (hi - lo)[:, None] * frac[None]
            else:
                fine = lo[:, None] + (hi - lo)[:, None] * frac[None, :, None]
            out[name] = fine.reshape(shape)
        self._last = {name: value[-1:] for name, value in fields.items()}
        return out

    def mechanics(self, trace: PhysicsTrace) -> FloatArray:
        """[12, m] normal, along-shear and across-shear load (N) of each sensor at the
        internal rate (rows ``3 s + (0, 1, 2)``)."""
        up = self.response.oversampling // 3
        f = self._interpolate(trace, up)
        axis = f["axis"]
        along = axis / np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-9)
        across = np.array([0.0, 1.0, 0.0])
        offsets = np.array(self.geometry.sensor_positions_mm) * 1e-3  # [4, 2] m
        pins = (f["pos"][None] + offsets[:, None, 0:1] * along[None]
                + offsets[:, None, 1:2] * across[None, None])  # [4, m, 3]
        weights = sensor_load_weights(pins, f["contact"], f["normal"], self.geometry)  # [4, m]
        horizontal = along[:, :2] / np.maximum(
            np.linalg.norm(along[:, :2], axis=1, keepdims=True), 1e-9)  # [m, 2]
        shear_along = (f["shear"] * horizontal).sum(1)  # [m]
        shear_across = f["shear"][:, 1]
        resp = self.response
        speed = np.abs(np.gradient(pins[:, :, 0], axis=1)) * self.internal_rate_hz  # [4, m]
        rows = []
        for s in range(self.geometry.n_sensors):
            height, slope = self.texture.at(s, pins[s, :, 0] * 1e3)
            load = f["normal"] * weights[s] + self.geometry.phalanx_coupling * f["bone"]
            slip = resp.slip_noise * np.minimum(speed[s] / 0.02, 3.0) * load
            normal = load * (1.0 + resp.texture_per_100um * height / 100.0)
            normal = normal + slip * self.rng.standard_normal(load.size)
            rows += [normal,
                     shear_along * weights[s] + resp.slope_shear * slope * load,
                     shear_across * weights[s]]
        return np.stack(rows)

    # ---- 2. anti-aliasing and decimation ---------------------------------------------------
    def _decimate(self, mech: FloatArray) -> FloatArray:
        taps = self.fir.size
        if self._history is None:
            self._history = np.repeat(mech[:, :1], taps - 1, axis=1)
        stream = np.concatenate([self._history, mech], axis=1)
        self._history = stream[:, -(taps - 1):]
        step = self.response.oversampling
        # Output sample k ends at internal index (taps - 1) + first + k * step.
        first = (step - 1 - self._phase) % step
        ends = np.arange(taps - 1 + first, stream.shape[1], step)
        self._phase = (self._phase + mech.shape[1]) % step
        windows = np.lib.stride_tricks.sliding_window_view(stream, taps, axis=1)
        return windows[:, ends - (taps - 1)] @ self.fir[::-1]  # [12, k]

    # ---- 3 and 4. piezoresistors and acquisition -------------------------------------------
    def window(self, trace: PhysicsTrace) -> FloatArray:
        """The 16 channels (mV) at 380 Hz over one trace: [16, n_steps * oversampling / 12].

        The trace's length must be a multiple of 3 physics steps (one 380 Hz sample).
        """
        if len(trace.tendon_m) % 3:
            raise ValueError(f"a trace must span whole 380 Hz samples (a multiple of 3 "
                             f"physics steps), got {len(trace.tendon_m)} steps")
        mech = self._decimate(self.mechanics(trace)).reshape(4, 3, -1)  # [sensor, n/t/t, k]
        resp = self.response
        per_arm = (resp.normal_mv_per_n * mech[:, None, 0]
                   + resp.shear_mv_per_n * (ARM_SIGNS[None, :, 0, None] * mech[:, None, 1]
                                            + ARM_SIGNS[None, :, 1, None] * mech[:, None, 2]))
        clean = per_arm.reshape(N_CHANNELS, -1) * self.gain[:, None]  # [16, k]
        return self._acquire(clean)

    def _acquire(self, clean: FloatArray) -> FloatArray:
        k = clean.shape[1]
        imp = self.imperfections
        rho = np.exp(-1.0 / (SAMPLE_RATE_HZ * imp.drift_time_s))
        kicks = self.rng.standard_normal((N_CHANNELS, k)) * np.sqrt(1 - rho**2)
        drift, zf = signal.lfilter([1.0], [1.0, -rho], kicks * self.drift_mv[:, None],
                                   axis=1, zi=(rho * self._drift)[:, None])
        self._drift = zf[:, 0] / rho
        t_s = (self._n_out + np.arange(k)) / SAMPLE_RATE_HZ
        self._n_out += k
        hum = self.hum_mv[:, None] * (
            np.sin(2 * np.pi * 50.0 * t_s[None] + self.hum_phase[0, :, None])
            + 0.3 * np.sin(2 * np.pi * 150.0 * t_s[None] + self.hum_phase[1, :, None]))
        noise = self.noise_mv[:, None] * self.rng.standard_normal((N_CHANNELS, k))
        raw = clean + self.offset_mv[:, None] + drift + hum + noise
        if self.dead_channels:
            raw[list(self.dead_channels)] = self.offset_mv[list(self.dead_channels), None]
        lsb = 2 * imp.full_scale_mv / 2**imp.bits
        return np.clip(np.round(raw / lsb), -(2 ** (imp.bits - 1)), 2 ** (imp.bits - 1) - 1) * lsb

    # ---- stream state for exact resume -----------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        return {"rng": self.rng.bit_generator.state, "history": self._history,
                "last": self._last, "phase": self._phase, "n_out": self._n_out,
                "drift": self._drift.copy(), "dead": self.dead_channels}

    def set_state(self, state: dict[str, Any]) -> None:
        self.rng.bit_generator.state = state["rng"]
        self._history, self._last = state["history"], state["last"]
        self._phase, self._n_out = int(state["phase"]), int(state["n_out"])
        self._drift = np.asarray(state["drift"], dtype=np.float64)
        self.dead_channels = tuple(state["dead"])
