"""The noise cost of the paper, Eq. (1), in the forms QuietPaw offers (SPEC Sec. 2, "Noise cost, revised").

`acoustic` (the default) measures what a floor radiates. Per physics substep k and foot i:

    u_ik   = max(0, -n . v)  of the substep before a touchdown, 0 on every other substep
             (normal approach speed; n the ground normal under the foot, z on flat ground)
    D_ik   = (F_ik - F_s)+   normal contact force above the static stance share F_s = m g / 2
             (m the environment's actual mass, payload included)
    w_ik   = |v - (n . v) n| tangential (sliding) speed of a foot in contact, 0 in the air
    s_ik   = the tangential speed of the substep before a touchdown, 0 on every other substep

    e_ik = l2 u_ik^2 / sv  +  l1 (D_ik / sF)^2 dt / T_F  +  l3 (w_ik^2 / sv) (dt / T_S) contact_ik
           +  l4 s_ik^2 / sv

with the paper's l1 = l2 = 0.5, sv = 0.5 m^2/s^2, sF = 50 N. T_F = 0.1 s: a 50 N excess held
for 0.1 s costs as much as one touchdown at u^2 = sv. T_S = 0.1 s and l3 = 0.1: sliding at
w^2 = sv for 0.1 s costs a fifth of that touchdown, still about 7x what the simulated
microphone hears of it on a hard floor, so a shuffle costs 11x a soft trot (docs/environment.md;
at l3 = 0.5 sliding was half of the quiet end's cost and the cost's level moved half as far as
the microphone, docs/experiments/2026-12-15-stalls.md). l4 charges a touchdown's tangential speed, the scuff the
simulated microphone hears at `Surface.scuff_efficiency` of a normal touchdown (0.003 on a hard
floor, so l4 = 0.003 l2 matches it). The step energy E_t = sum of e_ik over the policy step's
substeps and feet: additive, zero when standing still, never saturating.

Normalization (SPEC Sec. 2): the episode's normalized cost is a level in dB below a loud
reference energy E_ref, spread over the knob's span dL:

    c_hat = clip(1 + (10 / dL) log10(E_bar / E_ref), 0, 1)        E_bar: episode mean of E_t

so epsilon is linear in dB, and c_hat <= eps  <=>  E_bar <= d(eps) = E_ref 10^(-dL (1 - eps) / 10).
The learner's per-step cost is c_t = E_t / E_ref (additive, so GAE applies) with threshold
d(eps) / E_ref; the PID error is taken in the normalized (dB) units (`CostConfig.level`).

The reference is one energy for every speed (`reference = "constant"`), or a calibrated curve of
the commanded planar speed v_t (`reference = "speed"`, SPEC Sec. 2):

    E_ref(v) = e_ref (max(v, v_floor) / 1 m/s)^p,      c_t = E_t / E_ref(v_t)

so epsilon means the same at every speed: (1 - eps) dL decibels under E_ref at the commanded speed.
`e_ref` is then the reference at 1 m/s, placed a few dB above the free gait there (headroom, so an
untrained gait at epsilon 1 is not yet constrained), and p the free gait's energy-speed exponent.
`reference = "achieved"` takes the same curve at the trunk's planar speed (smoothed over
`REFERENCE_SMOOTHING_S`, starting each episode at the commanded speed) instead of the commanded one:
under the commanded speed, walking slower than asked is the cheapest way to be quiet (E ~ v^p), so a
constrained epsilon trades tracking for cost; under the achieved speed it asks for a quieter gait at
whatever speed is walked, and tracking is left to the reward.

`monotone` (the first implementation) and `literal` (Eq. (1) as printed, which falls as force
and impact speed grow) stay selectable: c_t is the mean over substeps of

    monotone: (1/4) sum_i [ l1 exp(min(F_i - Fmax, 0) / sF) contact_i + l2 (1 - exp(-v_i^2 / sv)) ]
    literal:  (1/4) sum_i [ l1 exp((Fmax - F_i) / sF) + l2 exp(-v_i^2 / sv) ] / (l1 exp(Fmax / sF) + l2)

with v_i the full foot speed before a touchdown and F_i the contact force magnitude; for them
c_hat is the episode mean of c_t itself and d(eps) = eps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from quietpaw.config import ConfigError
from quietpaw.validate import at_least, one_of, positive, require

COST_FORMS = ("acoustic", "monotone", "literal")
REFERENCES = ("constant", "speed", "achieved")  # E_ref for every speed, E_ref(v) of the commanded or the walked speed
REFERENCE_SMOOTHING_S = 0.5  # time constant (s) of the trunk speed reference "achieved" reads
GRAVITY = 9.81  # m/s^2, for the static stance share F_s = m g / 2
LEVEL_FLOOR = -1.0  # lowest unclipped level the PID sees (a silent step would be -inf)


@dataclass
class CostConfig:
    """Constants of the noise cost (SPEC Sec. 2). Every one is written into policy.json.

    form: "acoustic" (default), "monotone" or "literal" (see the module docstring).
    l1, l2, l3, l4: weights of the force, impact-speed, sliding and scuff terms (paper: l1 = l2 = 0.5).
    sigma_force: sF (N) (paper: 50).  sigma_vel: sv (m^2/s^2) (paper: 0.5).
    force_time_s: T_F (s), acoustic only: a 50 N excess held this long costs as much as one
        touchdown at u^2 = sv.  slide_time_s: T_S (s), acoustic only, the same for sliding.
    e_ref: E_ref, acoustic only: mean step energy E_t of the loud reference (the first CNCP
        policy at epsilon 1 and 2.25 m/s on scene_mjx; `quietpaw calibrate-cost`, docs/environment.md);
        with reference "speed" or "achieved", E_ref(1 m/s).
    delta_l_db: dL (dB), acoustic only: the knob's span; epsilon 0 asks for dL below E_ref.
    reference: "constant" (E_ref at every speed), "speed" (E_ref(v) of the commanded planar speed) or
        "achieved" (E_ref(v) of the trunk's smoothed planar speed); see the module docstring.
    ref_exponent: p of E_ref(v) (1), references "speed" and "achieved" only.  ref_floor_mps: v_floor (m/s), the
        speed below which E_ref(v) stays at E_ref(v_floor) (standing and turning in place).
    f_max: Fmax (N), monotone and literal only: 150 N, twice a trotting stance foot's load.
    """

    form: str = "acoustic"
    l1: float = 0.5
    l2: float = 0.5
    l3: float = 0.1
    l4: float = 0.0
    sigma_force: float = 50.0
    sigma_vel: float = 0.5
    force_time_s: float = 0.1
    slide_time_s: float = 0.1
    e_ref: float = 2.2
    delta_l_db: float = 20.0
    f_max: float = 150.0
    reference: str = "constant"
    ref_exponent: float = 1.75
    ref_floor_mps: float = 0.3

    def __post_init__(self) -> None:
        one_of("cost.form", self.form, COST_FORMS)
        one_of("cost.reference", self.reference, REFERENCES)
        for name in ("sigma_force", "sigma_vel", "force_time_s", "slide_time_s", "e_ref", "delta_l_db", "f_max",
                     "ref_floor_mps"):
            positive(f"cost.{name}", getattr(self, name))
        for name in ("l1", "l2", "l3", "l4", "ref_exponent"):
            at_least(f"cost.{name}", getattr(self, name), 0.0)
        if self.form != "acoustic":
            require(self.l1 + self.l2 <= 1 + 1e-9, "cost.l2", self.l2,
                    f"at most 1 - l1 = {1 - self.l1:g} (form {self.form} needs l1 + l2 <= 1)")

    # -- normalization (SPEC Sec. 2) ----------------------------------------------------
    def reference_energy(self, speed=None):
        """E_ref at planar speeds `speed` (m/s; float or array; commanded or achieved, as `reference` says):
        e_ref for reference "constant" (or `speed` None), e_ref (max(v, v_floor) / 1 m/s)^p otherwise."""
        if self.reference == "constant" or speed is None:
            return np.full(np.shape(speed), self.e_ref)
        v = np.maximum(np.asarray(speed, dtype=np.float64), self.ref_floor_mps)
        return self.e_ref * v ** self.ref_exponent

    @property
    def db_linear(self) -> bool:
        """True when the normalized cost is a dB level (acoustic), False when it is the mean c_t."""
        return self.form == "acoustic"

    def level(self, mean_cost):
        """Unclipped normalized level of a mean per-step cost (float or array): for acoustic
        1 + (10/dL) log10(mean c_t), floored at LEVEL_FLOOR; else the mean itself."""
        mean_cost = np.asarray(mean_cost, dtype=np.float64)
        if not self.db_linear:
            return mean_cost
        with np.errstate(divide="ignore"):
            return np.maximum(1.0 + self.db_re_ref(mean_cost) / self.delta_l_db, LEVEL_FLOOR)

    def normalized(self, mean_cost):
        """c_hat in [0, 1] of a mean per-step cost (the quantity compared with epsilon)."""
        return np.clip(self.level(mean_cost), 0.0, 1.0)

    def db_re_ref(self, mean_cost):
        """Level in dB relative to E_ref, 10 log10(E_bar / E_ref) (acoustic; NaN for the other forms)."""
        mean_cost = np.asarray(mean_cost, dtype=np.float64)
        if not self.db_linear:
            return np.full(mean_cost.shape, np.nan)
        with np.errstate(divide="ignore"):
            return 10.0 * np.log10(np.maximum(mean_cost, 0.0))

    def level_slope(self, mean_cost):
        """d level / d mean_cost at each mean per-step cost (float or array): the chain-rule factor that
        turns the gradient of E_bar into the gradient of the normalized level, 10 / (dL ln 10 E_bar) for
        acoustic, taken at d(0) / E_ref where E_bar is below it (c_hat is 0 there for every epsilon);
        1 for the other forms, whose level is the mean itself."""
        mean_cost = np.asarray(mean_cost, dtype=np.float64)
        if not self.db_linear:
            return np.ones(mean_cost.shape)
        return 10.0 / (self.delta_l_db * math.log(10.0) * np.maximum(mean_cost, self.threshold(0.0)))

    def threshold(self, epsilon):
        """d(eps) / E_ref: the mean per-step cost that c_hat <= eps allows (eps itself for the other forms)."""
        epsilon = np.asarray(epsilon, dtype=np.float64)
        if not self.db_linear:
            return epsilon
        return 10.0 ** (-self.delta_l_db * (1.0 - epsilon) / 10.0)


def measured_with(cfg: CostConfig, form: str = "acoustic") -> CostConfig:
    """`cfg` if it already is of `form`, else that form with its default constants: what evaluation,
    the demo and sim-to-sim measure noise with when a policy was trained on another form (the
    policy does not see the cost, so only the measurement changes)."""
    return cfg if cfg.form == form else CostConfig(form=form)


@dataclass
class FootEvents:
    """What the acoustic cost and the simulated microphone see per substep and foot, (..., S, 4).

    normal_speed: u, normal approach speed in the substep before a touchdown, 0 elsewhere (m/s).
    touchdown_tangential: tangential foot speed in that same substep, 0 elsewhere (m/s).
    slide_speed: tangential speed of a foot in contact, 0 in the air (m/s).
    force_excess: (F_n - F_s)+, normal force above the static stance share (N).
    impact_speed: full foot speed before a touchdown, 0 elsewhere (m/s), for monotone and literal.
    touchdown: bool, the foot touched down on this substep.
    """

    normal_speed: np.ndarray
    touchdown_tangential: np.ndarray
    slide_speed: np.ndarray
    force_excess: np.ndarray
    impact_speed: np.ndarray
    touchdown: np.ndarray

    def __getitem__(self, ids) -> FootEvents:
        """The events of environments `ids` (an index into the first axis)."""
        return FootEvents(*(getattr(self, f.name)[ids] for f in fields(self)))


def foot_events(contact: np.ndarray, foot_vel: np.ndarray, normal_force: np.ndarray, prev_contact: np.ndarray,
                prev_foot_vel: np.ndarray, mass, ground_normal: np.ndarray | None = None) -> FootEvents:
    """Per-substep foot events of one policy step.

    contact (N, S, 4) bool, foot_vel (N, S, 4, 3) world m/s and normal_force (N, S, 4) N of
    this policy step; prev_contact (N, 4) and prev_foot_vel (N, 4, 3) of the substep before
    it; mass (N,) or a number, kg (payload included); ground_normal (N, S, 4, 3) unit
    normals under the feet, None for flat ground (z).
    """
    n = np.array([0.0, 0.0, 1.0]) if ground_normal is None else ground_normal
    before = np.concatenate([prev_contact[:, None], contact[:, :-1]], axis=1)
    vel_before = np.concatenate([prev_foot_vel[:, None], foot_vel[:, :-1]], axis=1)
    touchdown = contact & ~before
    # approach speed along the normal of the ground the foot lands on (this substep's normal)
    vn_before = np.sum(vel_before * n, axis=-1)
    vt_before = np.linalg.norm(vel_before - vn_before[..., None] * n, axis=-1)
    vn = np.sum(foot_vel * n, axis=-1)
    vt = np.linalg.norm(foot_vel - vn[..., None] * n, axis=-1)
    stance_share = np.asarray(mass, dtype=np.float64) * GRAVITY / 2.0
    if stance_share.ndim:
        stance_share = stance_share[:, None, None]
    return FootEvents(
        normal_speed=np.where(touchdown, np.maximum(-vn_before, 0.0), 0.0),
        touchdown_tangential=np.where(touchdown, vt_before, 0.0),
        slide_speed=np.where(contact, vt, 0.0),
        force_excess=np.maximum(np.where(contact, normal_force, 0.0) - stance_share, 0.0),
        impact_speed=np.where(touchdown, np.linalg.norm(vel_before, axis=-1), 0.0),
        touchdown=touchdown,
    )


def substep_energy_terms(cfg: CostConfig, ev: FootEvents, contact: np.ndarray, dt: float) -> dict[str, np.ndarray]:
    """The terms of e_ik (acoustic form), each (N, S, 4): "impact", "force", "slide", "scuff"."""
    return {"impact": cfg.l2 * np.square(ev.normal_speed) / cfg.sigma_vel,
            "force": cfg.l1 * np.square(ev.force_excess / cfg.sigma_force) * (dt / cfg.force_time_s),
            "slide": cfg.l3 * (np.square(ev.slide_speed) / cfg.sigma_vel) * (dt / cfg.slide_time_s) * contact,
            "scuff": cfg.l4 * np.square(ev.touchdown_tangential) / cfg.sigma_vel}


def substep_energy(cfg: CostConfig, ev: FootEvents, contact: np.ndarray, dt: float) -> np.ndarray:
    """e_ik of the acoustic form, (N, S, 4); see the module docstring."""
    return sum(substep_energy_terms(cfg, ev, contact, dt).values())


def substep_cost(cfg: CostConfig, force: np.ndarray, contact: np.ndarray, v_impact: np.ndarray) -> np.ndarray:
    """The monotone or literal Eq. (1) per substep, (...) from per-foot arrays (..., 4); in [0, 1]."""
    if cfg.form == "monotone":
        force_term = cfg.l1 * np.exp(np.minimum(force - cfg.f_max, 0.0) / cfg.sigma_force) * contact
        speed_term = cfg.l2 * (1.0 - np.exp(-np.square(v_impact) / cfg.sigma_vel))
        return (force_term + speed_term).mean(axis=-1)
    if cfg.form == "literal":  # as printed, normalized by its largest value (F = 0, v = 0)
        top = cfg.l1 * np.exp(cfg.f_max / cfg.sigma_force) + cfg.l2
        raw = (cfg.l1 * np.exp((cfg.f_max - force) / cfg.sigma_force)
               + cfg.l2 * np.exp(-np.square(v_impact) / cfg.sigma_vel))
        return (raw / top).mean(axis=-1)
    raise ConfigError(f"substep_cost: form {cfg.form!r} has no per-substep [0, 1] cost; use step_cost")


def step_cost(cfg: CostConfig, ev: FootEvents, contact: np.ndarray, force: np.ndarray, dt: float,
              speed: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The learner's per-step cost c_t (N,) and its per-substep parts (N, S).

    acoustic: c_t = E_t / E_ref(v_t), the parts e_k / E_ref(v_t) (summed over feet), v_t the
    planar speed `speed` (N,) m/s its reference reads (unused by reference "constant"); monotone and
    literal: c_t = mean over substeps of Eq. (1), the parts its per-substep values.
    force (N, S, 4) is the contact force magnitude (monotone, literal).
    """
    if cfg.form == "acoustic":
        e_ref = cfg.reference_energy(speed)
        parts = substep_energy(cfg, ev, contact, dt).sum(axis=-1) / np.reshape(e_ref, (-1, 1))
        return parts.sum(axis=1), parts
    parts = substep_cost(cfg, force, contact, ev.impact_speed)
    return parts.mean(axis=1), parts
