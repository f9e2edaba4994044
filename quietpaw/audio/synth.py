"""Simulated microphone: a footstep sound track and dB proxy from a rollout's contacts (Sec. III-A, IV-A).

Simulation has no sound (paper Sec. III-A), so this is a PROXY, not a measurement: a
plausible track built from the same quantities as the noise cost (touchdown speeds and
contact forces), then run through the recording pipeline of `quietpaw.audio.spl`.
Per foot i and physics substep k (time t_k = k dt):

    E_ik = 0.5 m_eff v_ik^2                                impact kinetic energy, J
    a_ik = sqrt(rho c eta E_ik / (2 pi e_h))               impact: energy eta E_ik radiated
                                                           into the half-space above the floor
         + g |F_ik - F_i,k-1| / (4 pi c sqrt(dt e_h))      force rate: a fraction g of the point-
                                                           force dipole p = dF/dt / (4 pi c r)
    p(t) = sum_ik a_ik / r_ik h(t - t_k)                   spherical spreading 1/r to the mic
    h(t) = exp(-t / tau) sin(2 pi f0 t),  e_h = integral of h^2 dt
    r_ik = |foot_pos_ik - (base_pos_k + mic_offset)|

Each term of a_ik is scaled so the resonance h carries the intended energy at r: an
impact's sound energy flux through a hemisphere of radius r is integral(p^2) 2 pi r^2 / (rho c).
Assumptions: one resonance per surface (f0, tau, eta, g in `Surface`); the trunk stays
level (the mic offset is applied in world axes, the log has no orientation); no
reflections, air absorption or propagation delay (under 1 ms at 0.3 m); the foot's
effective mass m_eff is a guess. Absolute dB values depend on these choices; compare
rollouts with the same surface and mic, not with real recordings.
"""

from __future__ import annotations

import io
import math
import os
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
from scipy import signal

from quietpaw.audio.spl import Audio, Calibration, SplConfig, SplReport, level_db, measure_spl, pressure
from quietpaw.audio.weighting import Weighting
from quietpaw.config import ConfigError, atomic_write_bytes

FEET = ("FL", "FR", "RL", "RR")  # foot order of every (T, 4) array


@dataclass(frozen=True)
class Surface:
    """Acoustics of one floor type under a Go2 foot."""

    resonance_hz: float  # centre frequency f0 of the footstep sound, Hz
    decay_s: float  # amplitude decay time constant tau of that sound, s
    impact_efficiency: float  # eta: fraction of the impact's kinetic energy radiated as sound, 1
    force_rate_gain: float  # g: fraction of the point-force dipole that contact-force changes radiate, 1

    def __post_init__(self) -> None:
        for name in ("resonance_hz", "decay_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"Surface.{name}: {value!r}, expected a positive number")
        for name in ("impact_efficiency", "force_rate_gain"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0 <= value <= 1):
                raise ConfigError(f"Surface.{name}: {value!r}, expected a number in [0, 1]")

    @property
    def resonance_energy_s(self) -> float:
        """e_h = integral over t >= 0 of (exp(-t/tau) sin(2 pi f0 t))^2 dt, s."""
        wt = 2 * math.pi * self.resonance_hz * self.decay_s
        return self.decay_s / 4 * wt**2 / (1 + wt**2)


# Plausible defaults, not fitted to recordings: a hard floor clicks high and long and
# radiates most; rubber and carpet thud lower, shorter and quieter (paper Sec. I, IV-D).
# With them a 2 Hz trot with 0.5 m/s touchdowns reads about 80 dB at the mic on "hard".
SURFACES: dict[str, Surface] = {
    "hard": Surface(resonance_hz=1200.0, decay_s=0.008, impact_efficiency=1e-4, force_rate_gain=0.005),
    "rubber": Surface(resonance_hz=400.0, decay_s=0.004, impact_efficiency=2e-5, force_rate_gain=0.002),
    "carpet": Surface(resonance_hz=250.0, decay_s=0.003, impact_efficiency=5e-6, force_rate_gain=0.001),
}


@dataclass(frozen=True)
class MicConfig:
    """The simulated microphone and the physics constants of the proxy."""

    sample_rate_hz: int = 44100  # sample rate of the track, Hz (the paper records at 44.1 kHz)
    mic_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.08)  # mic minus base position, world axes, m
    effective_mass_kg: float = 0.5  # m_eff: mass stopped at touchdown (foot, calf, part of thigh), kg
    min_distance_m: float = 0.05  # r is clamped to at least this, m
    air_density_kg_m3: float = 1.2  # rho, kg/m^3
    speed_of_sound_m_s: float = 343.0  # c, m/s
    peak_full_scale: float = 0.5  # peak of the track as a fraction of full scale (-6 dBFS)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "mic_offset_m":
                if len(value) != 3 or not all(math.isfinite(v) for v in value):
                    raise ConfigError(f"MicConfig.mic_offset_m: {value!r}, expected 3 finite numbers (m)")
            elif not (math.isfinite(value) and value > 0):
                raise ConfigError(f"MicConfig.{f.name}: {value!r}, expected a positive number")
        if self.peak_full_scale >= 1:
            raise ConfigError(f"MicConfig.peak_full_scale: {self.peak_full_scale!r}, expected < 1 (no clipping)")


@dataclass(frozen=True)
class ContactLog:
    """Per-physics-substep foot contacts of one rollout (feet FL, FR, RL, RR), as the simulator logs them."""

    dt: float  # physics substep, s
    impact_speed: np.ndarray  # (T, 4) m/s: foot speed just before touchdown on that substep, 0 elsewhere
    contact_force: np.ndarray  # (T, 4) N: contact force magnitude per foot
    foot_pos: np.ndarray  # (T, 4, 3) m, world
    base_pos: np.ndarray  # (T, 3) m, world

    def __post_init__(self) -> None:
        if isinstance(self.dt, bool) or not isinstance(self.dt, (int, float, np.number)) or not self.dt > 0:
            raise ValueError(f"ContactLog.dt: {self.dt!r}, expected a positive number of seconds")
        object.__setattr__(self, "dt", float(self.dt))
        if not math.isfinite(self.dt):
            raise ValueError(f"ContactLog.dt: {self.dt!r}, expected a finite number of seconds")
        arrays = {name: np.asarray(getattr(self, name), dtype=np.float64) for name in _ARRAY_SHAPES}
        n_steps = arrays["impact_speed"].shape[0] if arrays["impact_speed"].ndim else 0
        for name, tail in _ARRAY_SHAPES.items():
            value = arrays[name]
            if value.shape != (n_steps, *tail) or n_steps == 0:
                expected = "x".join(["T", *map(str, tail)])
                raise ValueError(f"ContactLog.{name}: shape {value.shape}, expected ({expected}), T >= 1 substeps")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"ContactLog.{name}: contains NaN or infinite values")
            object.__setattr__(self, name, value)
        for name in ("impact_speed", "contact_force"):
            if np.any(arrays[name] < 0):
                raise ValueError(f"ContactLog.{name}: has negative values, expected magnitudes >= 0")

    @property
    def num_substeps(self) -> int:
        return self.impact_speed.shape[0]

    @classmethod
    def load(cls, path: str | os.PathLike) -> ContactLog:
        """Read a `.npz` with arrays dt, impact_speed, contact_force, foot_pos, base_pos (others ignored)."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"contact log {path} does not exist")
        try:
            archive = np.load(path, allow_pickle=False)
        except (OSError, EOFError, ValueError) as exc:
            raise ValueError(f"cannot read contact log {path} as .npz: {exc}") from None
        if not isinstance(archive, np.lib.npyio.NpzFile):
            raise ValueError(f"contact log {path} holds a single array; expected an .npz archive of named arrays")
        with archive:
            values = {k: archive[k] for k in archive.files}
        missing = [k for k in ("dt", *_ARRAY_SHAPES) if k not in values]
        if missing:
            raise ValueError(f"contact log {path} lacks {missing}; expected keys dt, {', '.join(_ARRAY_SHAPES)}")
        if values["dt"].size != 1:
            raise ValueError(f"contact log {path}: dt has shape {values['dt'].shape}, expected a scalar")
        return cls(dt=float(values["dt"]), **{k: values[k] for k in _ARRAY_SHAPES})

    def save(self, path: str | os.PathLike) -> None:
        """Write the log atomically as `.npz` (the format `load` reads)."""
        buf = io.BytesIO()
        np.savez(buf, dt=np.float64(self.dt), **{k: getattr(self, k) for k in _ARRAY_SHAPES})
        atomic_write_bytes(path, buf.getvalue())


_ARRAY_SHAPES: dict[str, tuple[int, ...]] = {
    "impact_speed": (4,),
    "contact_force": (4,),
    "foot_pos": (4, 3),
    "base_pos": (3,),
}


def get_surface(surface: Surface | str) -> Surface:
    """`surface` itself, or the preset of that name in SURFACES."""
    if isinstance(surface, Surface):
        return surface
    if surface not in SURFACES:
        raise ValueError(f"surface {surface!r} is not one of {sorted(SURFACES)}")
    return SURFACES[surface]


def synthesize(log: ContactLog, surface: Surface | str = "hard", mic: MicConfig = MicConfig()) -> np.ndarray:
    """Sound pressure at the mic, Pa, at `mic.sample_rate_hz`, lasting as long as the rollout."""
    surface = get_surface(surface)
    rho, c, e_h = mic.air_density_kg_m3, mic.speed_of_sound_m_s, surface.resonance_energy_s
    mic_pos = log.base_pos + np.asarray(mic.mic_offset_m)
    r = np.maximum(np.linalg.norm(log.foot_pos - mic_pos[:, None, :], axis=-1), mic.min_distance_m)

    energy = 0.5 * mic.effective_mass_kg * log.impact_speed**2
    a_impact = np.sqrt(rho * c * surface.impact_efficiency * energy / (2 * math.pi * e_h))
    force_step = np.abs(np.diff(log.contact_force, axis=0, prepend=log.contact_force[:1]))
    a_force = surface.force_rate_gain * force_step / (4 * math.pi * c * math.sqrt(log.dt * e_h))
    amplitude = ((a_impact + a_force) / r).sum(axis=1)  # Pa, per substep, all feet

    fs = mic.sample_rate_hz
    n = max(1, round(log.num_substeps * log.dt * fs))
    sample_of_substep = np.minimum(np.round(np.arange(log.num_substeps) * log.dt * fs).astype(int), n - 1)
    excitation = np.zeros(n)
    np.add.at(excitation, sample_of_substep, amplitude)
    # h[n] = q^n sin(w n) is the impulse response of this two-pole resonator.
    q, w = math.exp(-1.0 / (surface.decay_s * fs)), 2 * math.pi * surface.resonance_hz / fs
    return signal.lfilter([0.0, q * math.sin(w)], [1.0, -2 * q * math.cos(w), q * q], excitation)


def simulate_recording(
    log: ContactLog, surface: Surface | str = "hard", mic: MicConfig = MicConfig(), name: str = "rollout"
) -> tuple[Audio, Calibration]:
    """The synthesized track as a recording called `name`, peak at `mic.peak_full_scale`, and its calibration."""
    p = synthesize(log, surface, mic)
    peak = float(np.max(np.abs(p)))
    if peak == 0:
        raise ValueError("the rollout makes no sound: no touchdowns and no change of contact force")
    gain = peak / mic.peak_full_scale
    kind = surface if isinstance(surface, str) else "custom"
    fs = float(mic.sample_rate_hz)
    calibration = Calibration(gain, f"simulated microphone, {kind} surface (a proxy, not a measurement)", fs)
    return Audio(p / gain, fs, f"{name} (simulated, {kind} surface)"), calibration


def write_wav(path: str | os.PathLike, audio: Audio) -> None:
    """Write `audio` atomically as 24-bit PCM WAV (samples in file units, full scale = 1)."""
    import soundfile

    buf = io.BytesIO()
    soundfile.write(buf, audio.samples, round(audio.sample_rate_hz), format="WAV", subtype="PCM_24")
    atomic_write_bytes(path, buf.getvalue())


def measure_rollout(
    log: ContactLog, surface: Surface | str = "hard", mic: MicConfig = MicConfig(), config: SplConfig = SplConfig()
) -> SplReport:
    """The full dB report (level, timeline) of the simulated track; no background."""
    audio, calibration = simulate_recording(log, surface, mic)
    return measure_spl(audio, calibration, config=config)


def db_proxy(
    log: ContactLog, surface: Surface | str = "hard", mic: MicConfig = MicConfig(), weighting: Weighting = "Z"
) -> float:
    """dB SPL proxy of a rollout at the simulated mic: 20 log10(RMS / 20 uPa) over the whole rollout."""
    audio, calibration = simulate_recording(log, surface, mic)
    return level_db(float(np.mean(pressure(audio, calibration, weighting) ** 2)))
