"""Simulated microphone (SPEC Sec. 5; paper Sec. III-A, IV-D): footstep sound levels from touchdown impulses.

Simulation has no sound (paper Sec. III-A), so this is a PROXY built to hear what the
acoustic noise cost hears (`quietpaw.task.cost`) and to be checkable on its own. Every
sound comes from a force pulse on the floor at a foot:

- a touchdown at normal approach speed u gives the normal impulse J = m_n u (m_n the
  effective mass of the foot along the normal, `MicConfig.effective_mass_kg`), delivered as
  a half-sine force pulse F(t) = (pi J / 2 tau) sin(pi t / tau), 0 <= t <= tau, of Hertzian
  duration tau = tau_1 (u / 1 m/s)^(-1/5) (shorter for faster impacts; tau_1 per surface);
- the tangential speed of a touchdown gives a scuff, the same pulse for the impulse m_n v_t
  at the much lower efficiency `Surface.scuff_efficiency`;
- a foot sliding in contact at speed w scrapes: per physics substep dt, a pulse for m_n w at
  efficiency `Surface.scrape_efficiency` * dt / T_S (T_S = 0.1 s: sliding for 0.1 s at w
  radiates that fraction of a touchdown at normal speed w, as the cost's sliding term); the
  creep of a standing foot (under 5 cm/s) is silent;
- the stance load is silent (a quasi-static force radiates tens of dB less than an impact).

Radiation: a point force on a large plate (below its critical frequency) radiates the power
W = rho0 F^2 / (2 pi c m''^2), independent of frequency (m'' the floor's mass per area). Spread
over the half space above the floor, the pressure at distance r from the foot is

    p(t) = sqrt(eta) rho0 F(t) / (2 pi m'' r)                   (eta: the surface's radiation efficiency)

The level is an equivalent continuous level over the rollout, L_eq = 10 log10(<p^2> / p_ref^2),
with frequency weighting (A by default: the A-weighted energy of each pulse from its spectrum
|F(f)| = J |cos(pi f tau) / (1 - 4 f^2 tau^2)| and the IEC 61672-1 A curve), plus a
background level added energetically (`MicConfig.background_db`), so a robot standing still
reads the background. Pulses are treated as incoherent (energies add): touchdowns last
about 1 ms and are tens of ms apart. `synthesize` also writes the pressure track itself
(for WAV files), whose level through the recording pipeline of `quietpaw.audio.spl` agrees.

Assumptions (stated, not fitted to recordings): the surface constants in SURFACES; m_n =
0.65 kg; the mic rides on the trunk (`mic_offset_m` in world axes); no reflections, air
absorption, structure-borne sound of the robot itself, or motor noise. Compare rollouts
with the same surface and mic, not with real recordings.
"""

from __future__ import annotations

import io
import math
import os
from dataclasses import dataclass, fields
from functools import lru_cache
from pathlib import Path

import numpy as np

from quietpaw.audio.spl import P_REF_PA, Audio, Calibration, SplConfig, SplReport, level_db, measure_spl
from quietpaw.audio.weighting import Weighting, check_weighting, a_weighting_db
from quietpaw.config import atomic_write_bytes
from quietpaw.robots.go2 import NUM_FEET
from quietpaw.validate import finite, in_range, is_number, positive, require

SLIDE_TIME_S = 0.1  # T_S: sliding this long at w radiates scrape_efficiency x a touchdown at w (s)
MIN_SCRAPE_SPEED = 0.05  # m/s: slower sliding (the creep of a standing foot in soft contact) is silent
MIN_PULSE_S, MAX_PULSE_S = 5e-5, 0.1  # Hertzian durations are clipped to this range (s)


@dataclass(frozen=True)
class Surface:
    """Acoustics of one floor under a Go2 foot (assumptions, docs/audio.md)."""

    pulse_s: float  # tau_1: Hertzian contact duration of a touchdown at 1 m/s, s
    plate_mass_kg_m2: float  # m'': the floor's mass per unit area (point-force radiation law), kg/m^2
    radiation_efficiency: float  # eta: fraction of the bare-plate law's power radiated (coverings absorb), 1
    scuff_efficiency: float  # touchdown tangential speed: fraction of a touchdown's sound at that speed, 1
    scrape_efficiency: float  # sliding for T_S at w: fraction of a touchdown's sound at normal speed w, 1

    def __post_init__(self) -> None:
        in_range("Surface.pulse_s", self.pulse_s, MIN_PULSE_S, MAX_PULSE_S, f"{MIN_PULSE_S:g} to {MAX_PULSE_S:g} s",
                 unit="s")
        positive("Surface.plate_mass_kg_m2", self.plate_mass_kg_m2)
        for name in ("radiation_efficiency", "scuff_efficiency", "scrape_efficiency"):
            in_range(f"Surface.{name}", getattr(self, name), 0.0, 1.0)


# Assumptions. Durations are short enough that an impact's A-weighted energy follows the
# impulse law (energy ~ J^2, about 21 dB(A) per decade of touchdown speed with the Hertzian
# u^-1/5) on hard floors, as SPEC Sec. 2 states; a soft covering lengthens the pulse (a low
# thud, cut by A-weighting) and absorbs. Concrete slabs weigh ~250 kg/m^2, a timber floor ~25.
SURFACES: dict[str, Surface] = {
    "hard": Surface(pulse_s=0.0001, plate_mass_kg_m2=250.0, radiation_efficiency=1.0,
                    scuff_efficiency=0.003, scrape_efficiency=0.03),  # tile or concrete
    "wood": Surface(pulse_s=0.0002, plate_mass_kg_m2=25.0, radiation_efficiency=1.0,
                    scuff_efficiency=0.003, scrape_efficiency=0.03),  # suspended timber floor
    "rubber": Surface(pulse_s=0.001, plate_mass_kg_m2=250.0, radiation_efficiency=0.5,
                      scuff_efficiency=0.002, scrape_efficiency=0.02),  # rubber mat on concrete
    "carpet": Surface(pulse_s=0.003, plate_mass_kg_m2=250.0, radiation_efficiency=0.3,
                      scuff_efficiency=0.002, scrape_efficiency=0.02),  # carpet on concrete
}


@dataclass(frozen=True)
class MicConfig:
    """The simulated microphone and the physics constants of the proxy."""

    sample_rate_hz: int = 44100  # sample rate of the track, Hz (the paper records at 44.1 kHz)
    mic_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.08)  # mic minus base position, world axes, m
    effective_mass_kg: float = 0.65  # m_n: effective mass of a foot along the normal (SPEC Sec. 5), kg
    min_distance_m: float = 0.05  # r is clamped to at least this, m
    air_density_kg_m3: float = 1.2  # rho0, kg/m^3
    background_db: float = 30.0  # ambient level at the mic, added energetically (quiet room), dB
    peak_full_scale: float = 0.5  # peak of the written track as a fraction of full scale (-6 dBFS)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "mic_offset_m":
                require(len(value) == 3 and all(is_number(v) for v in value), "MicConfig.mic_offset_m", value,
                        "3 finite numbers (m)")
            elif f.name == "background_db":
                finite("MicConfig.background_db", value, "a finite level in dB")
            else:
                positive(f"MicConfig.{f.name}", value)
        require(self.peak_full_scale < 1, "MicConfig.peak_full_scale", self.peak_full_scale, "< 1 (no clipping)")


_ARRAY_SHAPES: dict[str, tuple[int, ...]] = {  # per substep; feet in `robots.go2.FEET` order
    "normal_speed": (NUM_FEET,),
    "touchdown_tangential": (NUM_FEET,),
    "slide_speed": (NUM_FEET,),
    "foot_pos": (NUM_FEET, 3),
    "base_pos": (3,),
}
_SPEEDS = ("normal_speed", "touchdown_tangential", "slide_speed")
LOG_FIELDS = tuple(_ARRAY_SHAPES)  # the array fields of a ContactLog, in order


@dataclass(frozen=True)
class ContactLog:
    """Per-physics-substep foot events of one rollout (feet `robots.go2.FEET`: FL, FR, RL, RR), as `quietpaw.task.cost`
    computes them (`FootEvents`), with the foot and trunk positions."""

    dt: float  # physics substep, s
    normal_speed: np.ndarray  # (T, 4) m/s: normal approach speed of a touchdown on that substep, 0 elsewhere
    touchdown_tangential: np.ndarray  # (T, 4) m/s: tangential speed of that touchdown, 0 elsewhere
    slide_speed: np.ndarray  # (T, 4) m/s: tangential speed of a foot in contact, 0 in the air
    foot_pos: np.ndarray  # (T, 4, 3) m, world
    base_pos: np.ndarray  # (T, 3) m, world

    def __post_init__(self) -> None:
        if isinstance(self.dt, bool) or not isinstance(self.dt, (int, float, np.number)) or not self.dt > 0:
            raise ValueError(f"ContactLog.dt: {self.dt!r}, expected a positive number of seconds")
        object.__setattr__(self, "dt", float(self.dt))
        if not math.isfinite(self.dt):
            raise ValueError(f"ContactLog.dt: {self.dt!r}, expected a finite number of seconds")
        arrays = {name: np.asarray(getattr(self, name), dtype=np.float64) for name in _ARRAY_SHAPES}
        n_steps = arrays["normal_speed"].shape[0] if arrays["normal_speed"].ndim else 0
        for name, tail in _ARRAY_SHAPES.items():
            value = arrays[name]
            if value.shape != (n_steps, *tail) or n_steps == 0:
                expected = "x".join(["T", *map(str, tail)])
                raise ValueError(f"ContactLog.{name}: shape {value.shape}, expected ({expected}), T >= 1 substeps")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"ContactLog.{name}: contains NaN or infinite values")
            object.__setattr__(self, name, value)
        for name in _SPEEDS:
            if np.any(arrays[name] < 0):
                raise ValueError(f"ContactLog.{name}: has negative values, expected speeds >= 0")

    @property
    def num_substeps(self) -> int:
        return self.normal_speed.shape[0]

    @property
    def duration_s(self) -> float:
        return self.num_substeps * self.dt

    def touchdown_stats(self) -> tuple[float, float]:
        """(mean normal touchdown speed m/s, cadence in touchdowns per second over all feet);
        NaN speed without touchdowns. A touchdown is a substep with a normal or tangential speed."""
        touchdown = (self.normal_speed > 0) | (self.touchdown_tangential > 0)
        count = int(touchdown.sum())
        speed = float(self.normal_speed[touchdown].mean()) if count else math.nan
        return speed, count / self.duration_s

    @classmethod
    def load(cls, path: str | os.PathLike) -> ContactLog:
        """Read a `.npz` with arrays dt, normal_speed, touchdown_tangential, slide_speed, foot_pos,
        base_pos (others ignored)."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"contact log {path} does not exist" if not path.exists()
                                    else f"contact log {path} is not a file")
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


def empty_log_arrays(num_envs: int, num_substeps: int) -> dict[str, np.ndarray]:
    """Zeroed (num_envs, num_substeps, ...) arrays of every ContactLog field, for recorders."""
    return {k: np.zeros((num_envs, num_substeps, *tail), np.float32) for k, tail in _ARRAY_SHAPES.items()}


def step_log_arrays(events, foot_pos: np.ndarray, base_pos: np.ndarray) -> dict[str, np.ndarray]:
    """One policy step's ContactLog fields (N, S, ...) from `quietpaw.task.cost.FootEvents`, the
    substep foot positions (N, S, 4, 3) and the trunk positions (N, S, 3)."""
    return {"normal_speed": events.normal_speed, "touchdown_tangential": events.touchdown_tangential,
            "slide_speed": events.slide_speed, "foot_pos": foot_pos, "base_pos": base_pos}


def get_surface(surface: Surface | str) -> Surface:
    """`surface` itself, or the preset of that name in SURFACES."""
    if isinstance(surface, Surface):
        return surface
    if surface not in SURFACES:
        raise ValueError(f"surface {surface!r} is not one of {sorted(SURFACES)}")
    return SURFACES[surface]


# ---------------------------------------------------------------- pulses


@dataclass(frozen=True)
class Pulses:
    """Every force pulse of a rollout: time (s), impulse J (N s), duration tau (s) and the
    pressure scale k (Pa per N) at the mic, so that p(t) = k F(t)."""

    time_s: np.ndarray
    impulse: np.ndarray
    duration_s: np.ndarray
    scale: np.ndarray


def hertz_duration(surface: Surface, speed: np.ndarray) -> np.ndarray:
    """Contact duration tau = tau_1 (v / 1 m/s)^(-1/5) of a Hertzian impact at speed v (m/s), clipped."""
    with np.errstate(divide="ignore"):
        tau = surface.pulse_s * np.power(np.maximum(speed, 1e-9), -0.2)
    return np.clip(tau, MIN_PULSE_S, MAX_PULSE_S)


def pulses(log: ContactLog, surface: Surface | str = "hard", mic: MicConfig = MicConfig()) -> Pulses:
    """The touchdown, scuff and scrape pulses of `log` (see the module docstring)."""
    surface = get_surface(surface)
    mic_pos = log.base_pos + np.asarray(mic.mic_offset_m)
    r = np.maximum(np.linalg.norm(log.foot_pos - mic_pos[:, None, :], axis=-1), mic.min_distance_m)  # (T, 4)
    radiation = mic.air_density_kg_m3 / (2 * math.pi * surface.plate_mass_kg_m2 * r)  # Pa per N
    # A substep does not say when in it a foot landed: feet are spread over it, evenly apart,
    # so that simultaneous touchdowns of a trot's diagonal pair do not add up coherently.
    t = (np.arange(log.num_substeps) * log.dt)[:, None] + (np.arange(NUM_FEET) + 0.5) * log.dt / NUM_FEET
    kinds = ((log.normal_speed, 1.0), (log.touchdown_tangential, surface.scuff_efficiency),
             (log.slide_speed, surface.scrape_efficiency * log.dt / SLIDE_TIME_S))
    parts = []
    for (speed, efficiency), threshold in zip(kinds, (0.0, 0.0, MIN_SCRAPE_SPEED)):
        on = speed > threshold
        if efficiency > 0 and on.any():
            amplitude = math.sqrt(surface.radiation_efficiency * efficiency) * radiation[on]
            parts.append((t[on], mic.effective_mass_kg * speed[on], hertz_duration(surface, speed[on]), amplitude))
    if not parts:
        return Pulses(*(np.zeros(0) for _ in range(4)))
    return Pulses(*(np.concatenate(column) for column in zip(*parts)))


@lru_cache(maxsize=8)
def _weighted_energy_table(weighting: Weighting) -> tuple[np.ndarray, np.ndarray]:
    """log(tau) grid and the weighted energy integral(F_w^2 dt) of a unit-impulse half-sine of duration tau."""
    taus = np.geomspace(MIN_PULSE_S, MAX_PULSE_S, 241)
    if weighting == "Z":
        return np.log(taus), math.pi**2 / (8 * taus)  # integral of F^2 dt = pi^2 J^2 / (8 tau)
    f = np.geomspace(1.0, 40000.0, 8000)
    gain2 = 10.0 ** (a_weighting_db(f) / 10.0)
    energies = []
    for tau in taus:
        x = 2 * f * tau
        with np.errstate(divide="ignore", invalid="ignore"):
            shape = np.where(np.abs(x - 1) < 1e-9, math.pi / 4, np.cos(math.pi * f * tau) / (1 - x**2))
        energies.append(2 * np.trapezoid(shape**2 * gain2, f))  # two-sided spectrum
    return np.log(taus), np.array(energies)


def pulse_energy(impulse: np.ndarray, duration_s: np.ndarray, weighting: Weighting = "A") -> np.ndarray:
    """Weighted energy integral(F_w(t)^2 dt) (N^2 s) of half-sine pulses of impulse J and duration tau."""
    log_tau, table = _weighted_energy_table(check_weighting(weighting))
    return np.square(impulse) * np.exp(np.interp(np.log(duration_s), log_tau, np.log(table)))


def pulse_energies(log: ContactLog, surface: Surface | str = "hard", mic: MicConfig = MicConfig(),
                   weighting: Weighting = "A") -> tuple[np.ndarray, np.ndarray]:
    """Time (s from the log's start) and weighted sound exposure integral(p_w^2 dt) (Pa^2 s) at the mic of
    every pulse of `log`, unordered."""
    p = pulses(log, surface, mic)
    return p.time_s, np.square(p.scale) * pulse_energy(p.impulse, p.duration_s, weighting)


def level_timeline(log: ContactLog, surface: Surface | str = "hard", mic: MicConfig = MicConfig(),
                   weighting: Weighting = "A", ends_s: np.ndarray | None = None, window_s: float | None = None
                   ) -> np.ndarray | float:
    """L_eq (dB, background included) over the whole rollout, or over [t - window_s, t] for each t in ends_s."""
    time_s, energy = pulse_energies(log, surface, mic, weighting)
    background = P_REF_PA**2 * 10.0 ** (mic.background_db / 10.0)
    if ends_s is None:
        return level_db(float(energy.sum()) / log.duration_s + background)
    order = np.argsort(time_s)
    times, cumulative = time_s[order], np.concatenate([[0.0], np.cumsum(energy[order])])
    ends = np.asarray(ends_s, dtype=np.float64)
    starts = np.maximum(ends - window_s, 0.0)
    inside = cumulative[np.searchsorted(times, ends, "left")] - cumulative[np.searchsorted(times, starts, "left")]
    span = np.maximum(ends - starts, 1e-12)
    return np.array([level_db(e / s + background) for e, s in zip(inside, span)])


def db_proxy(log: ContactLog, surface: Surface | str = "hard", mic: MicConfig = MicConfig(),
             weighting: Weighting = "A") -> float:
    """The simulated microphone's L_eq over the rollout, dB (A-weighted by default), background included."""
    return float(level_timeline(log, surface, mic, weighting))


# ---------------------------------------------------------------- the sound track


def synthesize(log: ContactLog, surface: Surface | str = "hard", mic: MicConfig = MicConfig()) -> np.ndarray:
    """Sound pressure at the mic from the footsteps alone (no background), Pa, at `mic.sample_rate_hz`."""
    p = pulses(log, surface, mic)
    fs = mic.sample_rate_hz
    n = max(1, round(log.duration_s * fs))
    track = np.zeros(n + round(MAX_PULSE_S * fs) + 2)
    for t0, j, tau, k in zip(p.time_s, p.impulse, p.duration_s, p.scale):
        start = int(math.ceil(t0 * fs))
        t = (np.arange(start, start + int(math.ceil(tau * fs)) + 1) / fs) - t0
        t = t[t <= tau]
        track[start:start + t.size] += k * (math.pi * j / (2 * tau)) * np.sin(math.pi * t / tau)
    return track[:n]


def simulate_recording(log: ContactLog, surface: Surface | str = "hard", mic: MicConfig = MicConfig(),
                       name: str = "rollout") -> tuple[Audio, Calibration]:
    """The synthesized track as a recording called `name`, peak at `mic.peak_full_scale`, and its calibration."""
    p = synthesize(log, surface, mic)
    peak = float(np.max(np.abs(p)))
    if peak == 0:
        raise ValueError("the rollout makes no sound: no touchdown and no sliding foot")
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


def measure_rollout(log: ContactLog, surface: Surface | str = "hard", mic: MicConfig = MicConfig(),
                    config: SplConfig = SplConfig()) -> SplReport:
    """The full dB report (level, timeline) of the synthesized track through the recording pipeline;
    footsteps only (no background)."""
    audio, calibration = simulate_recording(log, surface, mic)
    return measure_spl(audio, calibration, config=config)
