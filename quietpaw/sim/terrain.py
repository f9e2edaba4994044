"""Terrain for the paper's two evaluation columns (Sec. IV-B, Table I): even and rough ground.

`flat` is the scene's plane. `rough` replaces it with a random heightfield: a grid of
`resolution_m` cells over a `size_m` square whose heights are smoothed uniform noise
with peak-to-peak amplitude `amplitude_m`, the same field in every environment (each
environment spawns at its own random place on it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from quietpaw.config import ConfigError
from quietpaw.validate import at_least, in_range, positive

TERRAINS = ("flat", "rough")


@dataclass
class TerrainConfig:
    """Rough-ground shape (the kind, "flat" or "rough", is chosen by `EnvConfig.terrain`).

    amplitude_m: rough only, peak-to-peak height of the bumps (m). Default 0.06 m:
        uneven enough to disturb the gait at the Go2's 0.3 m leg length, low enough to walk.
    resolution_m: rough only, heightfield cell size (m).
    size_m: rough only, side of the square field (m), centred on the origin. Default 100 m: a
        robot spawned near the centre walking a whole 20 s episode at the fastest command
        (2.28 m/s) stays on it (`EnvConfig` checks this; off the field there is no ground).
    smoothing_cells: rough only, width of the box filter applied to the noise (cells).
    seed: rough only, seed of the height noise.
    """

    amplitude_m: float = 0.06
    resolution_m: float = 0.1
    size_m: float = 100.0
    smoothing_cells: int = 2
    seed: int = 0

    def __post_init__(self) -> None:
        at_least("terrain.amplitude_m", self.amplitude_m, 0.0, "a height >= 0 m")
        positive("terrain.resolution_m", self.resolution_m, "a cell size > 0 m")
        in_range("terrain.size_m", self.size_m, self.resolution_m, math.inf,
                 f"a side > resolution_m = {self.resolution_m:g} m", open_lo=True)


def heights(cfg: TerrainConfig) -> np.ndarray:
    """The rough field's heights (nrow, ncol), normalized to [0, 1] as MuJoCo expects."""
    n = int(round(cfg.size_m / cfg.resolution_m)) + 1
    rng = np.random.default_rng(cfg.seed)
    h = rng.uniform(0.0, 1.0, size=(n, n))
    k = max(1, int(cfg.smoothing_cells))
    if k > 1:
        kernel = np.ones(k) / k
        h = np.apply_along_axis(lambda r: np.convolve(r, kernel, mode="same"), 0, h)
        h = np.apply_along_axis(lambda r: np.convolve(r, kernel, mode="same"), 1, h)
    h -= h.min()
    span = h.max()
    return h / span if span > 0 else h


def check_kind(kind: str) -> None:
    """Raise a clear error for an unknown terrain name."""
    if kind not in TERRAINS:
        raise ConfigError(f"unknown terrain {kind!r}; expected one of {list(TERRAINS)}")


def apply(spec: mujoco.MjSpec, kind: str, cfg: TerrainConfig, floor_name: str = "floor") -> None:
    """Edit `spec` in place: keep the plane for flat ground, swap it for a heightfield when rough."""
    check_kind(kind)
    if kind == "flat":
        return
    floor = spec.geom(floor_name)
    if floor is None:
        raise ValueError(f"scene has no geom named {floor_name!r} to replace with terrain")
    h = heights(cfg)
    half = cfg.size_m / 2
    field = spec.add_hfield(
        name="terrain",
        nrow=h.shape[0],
        ncol=h.shape[1],
        size=[half, half, max(cfg.amplitude_m, 1e-4), 0.1],
        userdata=h.astype(np.float32).ravel().tolist(),
    )
    floor.type = mujoco.mjtGeom.mjGEOM_HFIELD
    floor.hfieldname = field.name
    # The heightfield's base sits at z = 0 and its bumps rise to amplitude_m: lower it by
    # half the amplitude so the mean ground height stays near z = 0.
    floor.pos = [0.0, 0.0, -cfg.amplitude_m / 2]


class HeightMap:
    """Ground height (m) at world xy, for spawning, height rewards and foot clearance."""

    def __init__(self, kind: str, cfg: TerrainConfig):
        check_kind(kind)
        self.flat = kind == "flat"
        if not self.flat:
            self.h = heights(cfg) * cfg.amplitude_m - cfg.amplitude_m / 2
            self.half = cfg.size_m / 2
            self.cell = cfg.size_m / (self.h.shape[0] - 1)

    def __call__(self, xy: np.ndarray) -> np.ndarray:
        """Heights under xy (..., 2): bilinear in the field, 0 on flat ground."""
        if self.flat:
            return np.zeros(xy.shape[:-1])
        c, r, fu, fv = self._cell(xy)
        h = self.h
        return ((1 - fu) * (1 - fv) * h[r, c] + fu * (1 - fv) * h[r, c + 1]
                + (1 - fu) * fv * h[r + 1, c] + fu * fv * h[r + 1, c + 1])

    def normal(self, xy: np.ndarray) -> np.ndarray:
        """Unit ground normals (..., 3) under xy (..., 2): of the bilinear surface, z on flat ground."""
        if self.flat:
            return np.broadcast_to(np.array([0.0, 0.0, 1.0]), (*xy.shape[:-1], 3))
        c, r, fu, fv = self._cell(xy)
        h = self.h
        dx = ((1 - fv) * (h[r, c + 1] - h[r, c]) + fv * (h[r + 1, c + 1] - h[r + 1, c])) / self.cell
        dy = ((1 - fu) * (h[r + 1, c] - h[r, c]) + fu * (h[r + 1, c + 1] - h[r, c + 1])) / self.cell
        n = np.stack([-dx, -dy, np.ones_like(dx)], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def _cell(self, xy: np.ndarray):
        """Column, row and fractional position of xy (..., 2) in the field's grid (a non-finite
        point, from a diverged simulation, is read at the centre)."""
        xy = np.where(np.isfinite(xy), xy, 0.0)
        n = self.h.shape[0] - 1
        # MuJoCo heightfield rows run along y, columns along x.
        u = np.clip((xy[..., 0] + self.half) / self.cell, 0, n - 1e-9)
        v = np.clip((xy[..., 1] + self.half) / self.cell, 0, n - 1e-9)
        c, r = np.floor(u).astype(int), np.floor(v).astype(int)
        return c, r, u - c, v - r
