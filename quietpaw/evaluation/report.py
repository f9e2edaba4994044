"""Report of paper Sec. IV-B/C: Tables I and II, Fig. 3 and Fig. 6 from evaluation CSVs.

`write_report` reads `EVAL_DIR/eval.csv` files (one row per run, terrain, epsilon and
target speed vx), pools them, and writes `report.md` plus PNG figures into one folder.
Every aggregate is computed per seed first and then shown as mean ± std over seeds
(population std, ddof 0); the paper's claims get a verdict from the same per-seed values
(`quietpaw.evaluation.claims`). Metric definitions and choices: docs/evaluation.md.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Callable, Hashable, Iterable, Mapping, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import TypeVar

import numpy as np

from quietpaw.config import atomic_write_bytes, save_json, to_dict
from quietpaw.evaluation import plots
from quietpaw.evaluation.pareto import (
    hypervolume,
    normalize,
    pareto_front,
    sparsity_pgmorl,
    sparsity_std,
)
from quietpaw.policy.methods import METHODS

CONDITIONED = tuple(m.name for m in METHODS.values() if m.conditioned)  # the methods of Table II and Fig. 3
TERRAINS = {"flat": "Even", "rough": "Rough"}  # terrain key -> Table I column
CSV_NAME = "eval.csv"
REPORT_NAME = "report.md"
CLAIMS_NAME = "claims.json"  # the Claims table's rows (quietpaw.evaluation.claims)
TABLE2_SCALE = 100.0  # Table II entries are in units of 1e-2, as in the paper
DIGITS = 3  # decimals shown in the tables
NO_DATA = "—"

K = TypeVar("K", bound=Hashable)


@dataclass(frozen=True)
class EvalRow:
    """One row of eval.csv: a run evaluated on one terrain at one (epsilon, vx).

    Only the columns the report uses; others in the file are ignored. For Oracle MORL
    rows `epsilon` and `violation` are filled in by `match_morl_epsilons`.
    """

    run: str  # run directory name
    method: str  # a key of `policy.methods.METHODS`
    seed: int
    terrain: str  # a key of TERRAINS
    epsilon: float  # noise constraint in [0, 1]; NaN for PPO
    cost_weight: float  # Oracle MORL's cost weight w in r - w*c; NaN otherwise
    vx: float  # target forward speed, m/s
    cost: float  # normalized episode cost in [0, 1], mean over episodes
    violation: float  # max(0, cost - epsilon), mean over episodes
    tracking_error: float  # m/s, mean over episodes of mean |v_cmd - v| after settling
    impact_speed_sq: float  # mean squared touchdown speed, m^2/s^2
    impact_force_top10: float  # mean of the top 10% per-substep contact forces, N
    # optional (NaN when the file lacks them): how loud, in the units a listener uses
    cost_db: float = math.nan  # the cost's level, dB re E_ref
    db_a: float = math.nan  # simulated microphone, dB(A)
    touchdown_speed: float = math.nan  # mean normal touchdown speed, m/s
    cadence: float = math.nan  # touchdowns per second
    cost_std: float = math.nan  # std of the normalized cost over the cell's episodes
    episodes: float = math.nan  # episodes in the cell
    fall_rate: float = math.nan  # fraction of the cell's episodes that fell
    speed: float = math.nan  # achieved forward speed after settling (m/s)


OPTIONAL_COLUMNS = ("cost_db", "db_a", "touchdown_speed", "cadence", "cost_std", "episodes", "fall_rate", "speed")
REQUIRED_COLUMNS = tuple(f.name for f in fields(EvalRow) if f.name not in OPTIONAL_COLUMNS)
_TEXT_COLUMNS = ("run", "method", "terrain")


@dataclass(frozen=True)
class Stat:
    """Mean and population standard deviation over seeds."""

    mean: float
    std: float


@dataclass(frozen=True)
class FrontMetrics:
    """Table II metrics of one Pareto front, in normalized objective units."""

    hypervolume: float
    sparsity_std: float
    sparsity_pgmorl: float


# ---------------------------------------------------------------- reading the CSVs


def load_eval(eval_dirs: Sequence[str | os.PathLike]) -> list[EvalRow]:
    """All rows of `eval.csv` in each of `eval_dirs`, Oracle MORL epsilons matched."""
    if not eval_dirs:
        raise ValueError("no evaluation folders given; expected at least one EVAL_DIR")
    rows = [row for d in eval_dirs for row in read_eval_csv(Path(d) / CSV_NAME)]
    if not rows:
        raise ValueError(f"no evaluation rows in {', '.join(str(d) for d in eval_dirs)}")
    return match_morl_epsilons(rows)


def read_eval_csv(path: Path) -> list[EvalRow]:
    """Parse one eval.csv; missing file, missing columns or bad values raise clearly."""
    if not path.is_file():
        raise FileNotFoundError(f"{path.parent}: no {path.name} (expected the evaluation's output there)")
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        missing = [c for c in REQUIRED_COLUMNS if c not in (reader.fieldnames or ())]
        if missing:
            raise ValueError(f"{path}: missing required column(s): {', '.join(missing)}")
        return [_parse_row(raw, f"{path}:{reader.line_num}") for raw in reader]


def _parse_row(raw: Mapping[str, str | None], where: str) -> EvalRow:
    values: dict[str, object] = {}
    for name in REQUIRED_COLUMNS + tuple(c for c in OPTIONAL_COLUMNS if c in raw):
        text = (raw[name] or "").strip()
        if name in _TEXT_COLUMNS:
            values[name] = text
        elif name == "seed":
            values[name] = _parse_number(int, text, f"{where}: seed")
        else:
            values[name] = _parse_number(float, text, f"{where}: {name}") if text else math.nan
    if values["method"] not in METHODS:
        raise ValueError(f"{where}: method {values['method']!r} is not one of {list(METHODS)}")
    if values["terrain"] not in TERRAINS:
        raise ValueError(f"{where}: terrain {values['terrain']!r} is not one of {list(TERRAINS)}")
    return EvalRow(**values)


def _parse_number(kind: type[int] | type[float], text: str, where: str) -> float | int:
    try:
        return kind(text)
    except ValueError:
        raise ValueError(f"{where}: expected {kind.__name__}, got {text!r}") from None


def epsilon_grid(rows: Iterable[EvalRow]) -> list[float]:
    """The distinct finite epsilons of the evaluation, ascending."""
    return sorted({r.epsilon for r in rows if math.isfinite(r.epsilon)})


def match_morl_epsilons(rows: list[EvalRow]) -> list[EvalRow]:
    """Give each Oracle MORL row the epsilon it is judged against, as the paper does.

    Per seed, the MORL runs sorted by ascending cost weight (loosest first) are matched
    to the evaluation epsilons sorted descending; their violation becomes
    max(0, cost - epsilon) of the mean cost. Seeds whose number of runs differs from
    the number of epsilons (or with a missing weight) stay unmatched (NaN).
    """
    grid = epsilon_grid(rows)
    weights: dict[int, dict[str, float]] = {}
    for r in rows:
        if METHODS[r.method].takes_cost_weight:
            weights.setdefault(r.seed, {})[r.run] = r.cost_weight
    matched: dict[tuple[int, str], float] = {}
    for seed, runs in weights.items():
        if len(runs) != len(grid) or not all(math.isfinite(w) for w in runs.values()):
            continue
        for run, eps in zip(sorted(runs, key=runs.__getitem__), reversed(grid)):
            matched[(seed, run)] = eps
    return [
        replace(r, epsilon=eps, violation=float(np.maximum(r.cost - eps, 0.0)))
        if METHODS[r.method].takes_cost_weight and (eps := matched.get((r.seed, r.run))) is not None
        else r
        for r in rows
    ]


# ---------------------------------------------------------------- aggregation


def _group(rows: Iterable[EvalRow], key: Callable[[EvalRow], K]) -> dict[K, list[EvalRow]]:
    groups: dict[K, list[EvalRow]] = {}
    for r in rows:
        groups.setdefault(key(r), []).append(r)
    return groups


def _finite_mean(values: Iterable[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else math.nan


def over_seeds(per_seed: Iterable[float]) -> Stat | None:
    """Mean ± population std of the finite per-seed values; None if there are none."""
    finite = [v for v in per_seed if math.isfinite(v)]
    return Stat(float(np.mean(finite)), float(np.std(finite))) if finite else None


def per_seed_average(rows: Iterable[EvalRow], column: str) -> dict[int, float]:
    """Per seed, the mean of `column` over all its rows (NaN where none is finite)."""
    return {seed: _finite_mean(getattr(r, column) for r in g) for seed, g in _group(rows, lambda r: r.seed).items()}


def seed_average(rows: Iterable[EvalRow], column: str) -> Stat | None:
    """Table I cell: per seed, mean of `column` over all its rows; then over seeds."""
    return over_seeds(per_seed_average(rows, column).values())


def objective_points(rows: Iterable[EvalRow]) -> np.ndarray:
    """(n, 2) array of finite (normalized cost, tracking error m/s) of `rows`."""
    pts = np.array([(r.cost, r.tracking_error) for r in rows], dtype=float).reshape(-1, 2)
    return pts[np.isfinite(pts).all(axis=1)]


def front_metrics(points: np.ndarray, ref: tuple[float, float]) -> FrontMetrics:
    """Hypervolume and both sparsities of the front of `points`, each objective divided by `ref`."""
    front = pareto_front(normalize(points, lo=(0.0, 0.0), hi=ref))
    return FrontMetrics(hypervolume(front, ref=(1.0, 1.0)), sparsity_std(front), sparsity_pgmorl(front))


def per_seed_front_metrics(
    rows: Iterable[EvalRow], ref: tuple[float, float]
) -> dict[int, dict[float, FrontMetrics]]:
    """metrics[seed][vx]: the points of one seed at one vx pooled over epsilon."""
    metrics: dict[int, dict[float, FrontMetrics]] = {}
    for (seed, vx), group in _group(rows, lambda r: (r.seed, r.vx)).items():
        points = objective_points(group)
        if points.shape[0]:
            metrics.setdefault(seed, {})[vx] = front_metrics(points, ref)
    return metrics


def per_seed_front_average(rows: Iterable[EvalRow], ref: tuple[float, float], name: str) -> dict[int, float]:
    """Per seed, the front metric `name` (a FrontMetrics field) averaged over its speeds (Table II's Avg.)."""
    return {seed: _pick(by_vx, name, None) for seed, by_vx in per_seed_front_metrics(rows, ref).items()}


def epsilon_curve(
    rows: Sequence[EvalRow], column: str, constant_over: Sequence[float] = ()
) -> plots.Curve | None:
    """`column` against epsilon: per seed mean over vx at each epsilon, then over seeds.

    Rows without epsilon (the unconstrained PPO) give a constant at the ends of
    `constant_over`, or no curve when it is empty.
    """
    by_eps = _group((r for r in rows if math.isfinite(r.epsilon)), lambda r: r.epsilon)
    if by_eps:
        points = [(eps, seed_average(g, column)) for eps, g in sorted(by_eps.items())]
    else:
        ends = (min(constant_over), max(constant_over)) if constant_over else ()
        points = [(eps, seed_average(rows, column)) for eps in ends]
    points = [(eps, s) for eps, s in points if s is not None]
    if not points:
        return None
    return plots.Curve(
        epsilon=np.array([eps for eps, _ in points]),
        mean=np.array([s.mean for _, s in points]),
        std=np.array([s.std for _, s in points]),
    )


# ---------------------------------------------------------------- markdown


def format_cells(stats: Sequence[Stat | None], lower_is_better: bool, scale: float = 1.0) -> list[str]:
    """'mean ± std' per cell ('—' for None); the best shown mean (ties included) in bold."""
    shown = [None if s is None else round(s.mean * scale, DIGITS) for s in stats]
    present = [v for v in shown if v is not None]
    best = (min if lower_is_better else max)(present) if present else None
    cells = []
    for s, v in zip(stats, shown):
        if s is None:
            cells.append(NO_DATA)
            continue
        text = f"{s.mean * scale:.{DIGITS}f} ± {s.std * scale:.{DIGITS}f}"
        cells.append(f"**{text}**" if v == best else text)
    return cells


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def _fmt(values: Iterable[float]) -> str:
    return "{" + ", ".join(f"{v:g}" for v in values) + "}"


def table1(rows: list[EvalRow]) -> str:
    """Table I: average cost violation and tracking error per method and terrain."""
    methods = [m for m in METHODS if any(r.method == m for r in rows)]
    cells = _group(rows, lambda r: (r.method, r.terrain))
    lines = []
    for column, title in (
        ("violation", "Avg normalized cost violation ↓"),
        ("tracking_error", "Avg tracking error (m/s) ↓"),
    ):
        per_terrain = [
            format_cells([seed_average(cells.get((m, t), []), column) for m in methods], lower_is_better=True)
            for t in TERRAINS
        ]
        lines.append([f"*{title}*"] + [""] * len(TERRAINS))
        lines += [[METHODS[m].label, *(col[i] for col in per_terrain)] for i, m in enumerate(methods)]
    header = ["Method", *(f"{name} terrain" for name in TERRAINS.values())]
    return markdown_table(header, lines)


KNOB_COLUMNS = (("cost", "c_hat", 3), ("cost_db", "level (dB re E_ref)", 1), ("db_a", "mic dB(A)", 1),
                ("touchdown_speed", "touchdown speed (m/s)", 2), ("cadence", "cadence (steps/s)", 1),
                ("tracking_error", "tracking error (m/s)", 3))


def knob_table(rows: list[EvalRow]) -> str | None:
    """The noise knob per conditioned method and terrain: at the smallest and the largest
    epsilon, each column's mean over speeds and seeds; None without conditioned rows."""
    grid = epsilon_grid(rows)
    keys = sorted({(r.method, r.terrain) for r in rows if r.method in CONDITIONED and math.isfinite(r.epsilon)},
                  key=lambda k: (list(METHODS).index(k[0]), k[1]))
    if len(grid) < 2 or not keys:
        return None
    lines = []
    for method, terrain in keys:
        for eps in (grid[0], grid[-1]):
            cell = [r for r in rows if (r.method, r.terrain, r.epsilon) == (method, terrain, eps)]
            means = [_finite_mean(getattr(r, c) for r in cell) for c, _, _ in KNOB_COLUMNS]
            lines.append([METHODS[method].label, TERRAINS[terrain], f"{eps:g}",
                          *(f"{v:.{d}f}" if math.isfinite(v) else NO_DATA for v, (_, _, d) in zip(means, KNOB_COLUMNS))])
    return markdown_table(["Method", "Terrain", "ε", *(h for _, h, _ in KNOB_COLUMNS)], lines)


def binding_table(rows: list[EvalRow]) -> str | None:
    """Per conditioned method, terrain and target speed: where on the epsilon axis the
    constraint starts to bind and what the knob moves there; None without conditioned rows.

    The constraint c_hat <= eps binds for eps below the c_hat of the largest epsilon (the gait
    the policy chooses when it is asked for nothing); the changes are smallest minus largest
    epsilon, means over seeds.
    """
    grid = epsilon_grid(rows)
    cells = _group((r for r in rows if r.method in CONDITIONED and math.isfinite(r.epsilon)),
                   lambda r: (r.method, r.terrain, r.vx))
    if len(grid) < 2 or not cells:
        return None

    def mean(cell: list[EvalRow], eps: float, column: str) -> float:
        return _finite_mean(getattr(r, column) for r in cell if r.epsilon == eps)

    def cell_text(value: float, digits: int) -> str:
        return f"{value:.{digits}f}" if math.isfinite(value) else NO_DATA

    lines = []
    for (method, terrain, vx), cell in sorted(cells.items(), key=lambda kv: (list(METHODS).index(kv[0][0]),
                                                                             kv[0][1], kv[0][2])):
        lo, hi = grid[0], grid[-1]
        lines.append([METHODS[method].label, TERRAINS[terrain], f"{vx:g}", cell_text(mean(cell, hi, "cost"), 2),
                      *(cell_text(mean(cell, lo, c) - mean(cell, hi, c), 1) for c in ("cost_db", "db_a")),
                      cell_text(mean(cell, hi, "tracking_error"), 2), cell_text(mean(cell, lo, "tracking_error"), 2)])
    return markdown_table(["Method", "Terrain", "vx (m/s)", f"binds below ε = c_hat at ε {grid[-1]:g}",
                           f"level change ε {grid[-1]:g} → {grid[0]:g} (dB)", "mic change (dB(A))",
                           f"tracking at ε {grid[-1]:g} (m/s)", f"tracking at ε {grid[0]:g} (m/s)"], lines)


TABLE2_COLUMNS = (  # FrontMetrics field, header, lower is better
    ("hypervolume", "Hypervolume ↑", False),
    ("sparsity_std", "Sparsity (std of gaps) ↓", True),
    ("sparsity_pgmorl", "Sparsity (PGMORL) ↓", True),
)


def table2(rows: list[EvalRow], terrain: str, ref: tuple[float, float]) -> str | None:
    """Table II for one terrain: hypervolume and both sparsities per vx (×1e-2), or None."""
    methods = [m for m in CONDITIONED if any(r.method == m and r.terrain == terrain for r in rows)]
    if not methods:
        return None
    metrics = {
        m: per_seed_front_metrics([r for r in rows if r.method == m and r.terrain == terrain], ref)
        for m in methods
    }
    speeds = sorted({vx for per_seed in metrics.values() for by_vx in per_seed.values() for vx in by_vx})
    body = []
    for vx in [*speeds, None]:
        cells = ["Avg." if vx is None else f"{vx:g}"]
        for name, _, lower in TABLE2_COLUMNS:
            stats = [over_seeds(_pick(by_vx, name, vx) for by_vx in metrics[m].values()) for m in methods]
            cells += format_cells(stats, lower_is_better=lower, scale=TABLE2_SCALE)
        body.append(cells)
    header = ["vx (m/s)"] + [f"{title} {METHODS[m].label}" for _, title, _ in TABLE2_COLUMNS for m in methods]
    return markdown_table(header, body)


def _pick(by_vx: Mapping[float, FrontMetrics], name: str, vx: float | None) -> float:
    """One seed's metric `name` at `vx`, or its mean over speeds when `vx` is None."""
    if vx is None:
        return _finite_mean(getattr(f, name) for f in by_vx.values())
    return getattr(by_vx[vx], name) if vx in by_vx else math.nan


# ---------------------------------------------------------------- figures


METHOD_COLORS = {m.label: f"C{i}" for i, m in enumerate(METHODS.values())}  # by display name
TERRAIN_COLORS = {f"{name} terrain": color for name, color in zip(TERRAINS.values(), ("tab:green", "tab:brown"))}


def write_figures(rows: list[EvalRow], out_dir: Path, ref: tuple[float, float]) -> dict[str, Path]:
    """Fig. 3 per terrain, Fig. 6, and the epsilon curves per terrain; {caption: PNG path}."""
    figures: dict[str, Path] = {}
    for terrain, name in TERRAINS.items():
        path = out_dir / f"pareto_{terrain}.png"
        caption = f"Fig. 3 — Pareto fronts per target speed, {name.lower()} terrain"
        if _pareto_figure([r for r in rows if r.terrain == terrain], ref, caption, path):
            figures[caption] = path
    path = out_dir / "cost_vs_impacts.png"
    if _impact_figure(rows, path):
        figures["Fig. 6 — normalized cost against impact speed and impact force"] = path
    for terrain, name in TERRAINS.items():
        path = out_dir / f"epsilon_curves_{terrain}.png"
        caption = f"Cost and tracking error against ε, {name.lower()} terrain"
        if _epsilon_figure([r for r in rows if r.terrain == terrain], epsilon_grid(rows), caption, path):
            figures[caption] = path
    return figures


def _pareto_figure(rows: list[EvalRow], ref: tuple[float, float], title: str, path: Path) -> bool:
    """Fig. 3 for one terrain: conditioned methods' points pooled over seeds and epsilon."""
    panels: dict[float, dict[str, np.ndarray]] = {}
    for m in CONDITIONED:
        for vx, group in _group((r for r in rows if r.method == m), lambda r: r.vx).items():
            points = objective_points(group)
            if points.shape[0]:
                panels.setdefault(vx, {})[METHODS[m].label] = points
    if panels:
        plots.plot_pareto_grid(panels, ref, METHOD_COLORS, title, path)
    return bool(panels)


def _epsilon_figure(rows: list[EvalRow], grid: Sequence[float], title: str, path: Path) -> bool:
    """Cost and tracking error against epsilon for every method evaluated on one terrain."""
    by_method = _group(rows, lambda r: r.method)
    curves: dict[str, dict[str, plots.Curve]] = {"cost": {}, "tracking_error": {}}
    for m in METHODS:
        for column, per_label in curves.items():
            span = grid if METHODS[m].unconstrained else ()
            curve = epsilon_curve(by_method[m], column, span) if m in by_method else None
            if curve is not None:
                per_label[METHODS[m].label] = curve
    if curves["cost"] or curves["tracking_error"]:
        plots.plot_epsilon_curves(curves["cost"], curves["tracking_error"], METHOD_COLORS, title, path)
    return bool(curves["cost"] or curves["tracking_error"])


def _impact_figure(rows: list[EvalRow], path: Path) -> bool:
    """Fig. 6: every row's cost against its impact speed and force, one colour per terrain."""
    groups = {}
    for terrain, group in _group(rows, lambda r: r.terrain).items():
        data = np.array([(r.cost, r.impact_speed_sq, r.impact_force_top10) for r in group], dtype=float)
        data = data[np.isfinite(data).all(axis=1)]
        if data.shape[0]:
            groups[f"{TERRAINS[terrain]} terrain"] = (data[:, 0], data[:, 1], data[:, 2])
    if groups:
        plots.plot_cost_vs_impacts(groups, TERRAIN_COLORS, path)
    return bool(groups)


# ---------------------------------------------------------------- the report


def write_report(
    eval_dirs: Sequence[str | os.PathLike], out_dir: str | os.PathLike, ref: tuple[float, float] = (1.0, 1.5),
    preface: str | None = None,
) -> Path:
    """Write `out_dir/report.md`, its PNG figures and `claims.json` (the verdicts of its Claims table) from
    the eval.csv of `eval_dirs`.

    `ref` is the hypervolume reference point (normalized cost, tracking error m/s);
    both objectives are divided by it before computing the Table II metrics.
    `preface`: a paragraph put right after the title (the sweep says there which runs went in).
    """
    if len(ref) != 2 or not all(math.isfinite(v) and v > 0 for v in ref):
        raise ValueError(f"ref: expected two positive numbers (cost, tracking error m/s), got {ref!r}")
    ref = (float(ref[0]), float(ref[1]))
    from quietpaw.evaluation.claims import claims_markdown, claims_note, evaluate_claims  # it reads this module

    rows = load_eval(eval_dirs)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    seeds = {m: len({r.seed for r in rows if r.method == m}) for m in METHODS}
    grid = epsilon_grid(rows)
    parts = [
        "# QuietPaw evaluation report",
        *([preface] if preface else []),
        f"Inputs: {', '.join(str(d) for d in eval_dirs)} ({len(rows)} rows). "
        "Seeds per method: " + ", ".join(f"{METHODS[m].label} {n}" for m, n in seeds.items() if n) + ".",
        f"Evaluation grid: ε ∈ {_fmt(grid)}; vx ∈ {_fmt(sorted({r.vx for r in rows}))} m/s.",
        "## Table I — average cost violation and tracking error",
        table1(rows),
        "Each cell: mean ± std (population, over seeds) of the per-seed average over ε and vx; "
        "the lowest mean of each column in bold; — where there is no data. Cost is the normalized "
        "episode cost in [0, 1] (no further normalization); violation = max(0, cost − ε). "
        "Oracle runs of one seed are pooled. Oracle MORL has no ε: per seed its runs sorted by "
        "ascending cost weight are matched to ε sorted descending (violation from the mean cost), "
        "— if its number of runs differs from the number of ε values. PPO is unconstrained (no violation).",
    ]
    knob = knob_table(rows)
    if knob:
        parts += ["## The noise knob", knob,
                  "Means over target speeds and seeds at the smallest and the largest ε. c_hat is the "
                  "normalized cost; its level is 10 log10(E_bar / E_ref) (acoustic cost); the microphone "
                  "is the simulated one (docs/audio.md); touchdown speed is the mean normal approach "
                  "speed and cadence the touchdowns per second, so quieter steps and fewer steps are "
                  "told apart. — where the evaluation did not measure it.",
                  "### Per target speed: where the constraint binds", binding_table(rows),
                  "Above the c_hat the policy reaches when asked for nothing (its largest ε), the "
                  "constraint is slack and ε has nothing to act on; the reach of the knob at a speed is "
                  "what the policy does below that point."]
    parts.append("## Table II — hypervolume and sparsity per target speed (×10⁻²)")
    note = (
        f"Reference point (normalized cost, tracking error) = ({ref[0]:g}, {ref[1]:g} m/s). "
        f"Normalization: cost / {ref[0]:g}, tracking error / {ref[1]:g} m/s, so the reference becomes "
        "(1, 1) and the hypervolume is the fraction of that box the front dominates; points beyond "
        "the reference add nothing. Per seed and vx, a method's points over ε form one front; cells "
        "are mean ± std over seeds, Avg. averages each seed over vx first. Sparsity (std of gaps): "
        "std of distances between neighbouring front points (paper). Sparsity (PGMORL): sum over "
        "objectives of squared gaps between sorted neighbours / (|P| − 1). Best in bold."
    )
    for terrain, name in TERRAINS.items():
        table = table2(rows, terrain, ref)
        parts += [f"### {name} terrain", *((table, note) if table else ("No conditioned method evaluated here.",))]
    claims = evaluate_claims(rows, ref)
    parts += ["## Claims", claims_markdown(claims) if claims else "No claim has both of its methods here.",
              claims_note()]
    parts.append("## Figures")
    for caption, path in write_figures(rows, out, ref).items():
        parts += [f"### {caption}", f"![{caption}]({path.name})"]
    save_json(out / CLAIMS_NAME, [to_dict(c) for c in claims])
    report = out / REPORT_NAME
    atomic_write_bytes(report, ("\n\n".join(parts) + "\n").encode())
    return report
