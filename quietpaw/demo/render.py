"""Video frames of the demo clips (SPEC Sec. 1, job 3: watch the robot at a chosen epsilon and see how loud it is).

`ClipRenderer` draws recorded simulation states offscreen with MuJoCo's renderer (the OpenGL
backend of `quietpaw.demo.gl`), from a camera that follows the trunk at a fixed angle to the
robot's heading at the start of the clip. `draw_overlay` writes epsilon, the commanded and
measured speed, the time and a noise meter (the dB SPL proxy of the simulated microphone and
the normalized cost over the clip's meter window) onto each frame with Pillow.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import mujoco
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from quietpaw.demo.clip import Clip, Recording
from quietpaw.sim import go2
from quietpaw.validate import integer, is_int, is_number, positive, require


@dataclass(frozen=True)
class RenderConfig:
    """Frame size, camera and noise meter.

    width, height: frame size (pixels; even numbers, as H.264 needs).
    distance_m: camera distance from the trunk (m).
    elevation_deg: camera elevation (degrees, negative looks down).
    azimuth_deg: camera azimuth relative to the robot's heading at the clip start (degrees;
        90 looks at its left side, so it walks from left to right).
    shadows: draw shadows (Mesa's software renderer is ~4x slower with them).
    reflection: draw the floor's reflection (about half of a frame's time with Mesa's software renderer).
    multisample: samples per pixel of the offscreen buffer (anti-aliasing; 0 renders a frame in less than
        half the time with Mesa's software renderer).
    meter_db: the noise meter's empty and full levels (simulated microphone, dB(A)).
    """

    width: int = 640
    height: int = 360
    distance_m: float = 1.7
    elevation_deg: float = -15.0
    azimuth_deg: float = 90.0
    shadows: bool = False
    reflection: bool = True
    multisample: int = 4
    meter_db: tuple[float, float] = (60.0, 95.0)

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            value = getattr(self, name)
            require(is_int(value) and value >= 64 and value % 2 == 0, f"render {name}", value,
                    "an even number of pixels >= 64")
        positive("render distance_m", self.distance_m, "a positive distance in m")
        integer("render multisample", self.multisample, 0, what="a number of samples >= 0")
        lo, hi = self.meter_db
        require(is_number(lo) and is_number(hi) and lo < hi, "render meter_db", self.meter_db,
                "(empty, full) dB with empty < full")


def heading_deg(qpos: np.ndarray) -> float:
    """Yaw of the free joint's quaternion qpos[3:7] (wxyz), degrees."""
    w, x, y, z = qpos[3:7]
    return math.degrees(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


class ClipRenderer:
    """Offscreen frames of one model; use as a context manager (it holds an OpenGL context)."""

    def __init__(self, model: mujoco.MjModel, cfg: RenderConfig = RenderConfig()) -> None:
        self.cfg = cfg
        # The offscreen framebuffer must hold the frame; the model passed in is changed accordingly.
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, cfg.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, cfg.height)
        model.vis.quality.offsamples = cfg.multisample
        self.model = model
        self.data = mujoco.MjData(model)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        self.camera.trackbodyid = go2.ModelIndex.of(model).base_body
        self.camera.distance = cfg.distance_m
        self.camera.elevation = cfg.elevation_deg
        self._renderer = mujoco.Renderer(model, cfg.height, cfg.width)

    def __enter__(self) -> ClipRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._renderer.close()

    def render(self, qpos: np.ndarray, azimuth_deg: float) -> np.ndarray:
        """The (height, width, 3) uint8 image of state `qpos` seen from `azimuth_deg`."""
        self.data.qpos[:] = qpos
        mujoco.mj_forward(self.model, self.data)
        self.camera.azimuth = azimuth_deg
        self._renderer.update_scene(self.data, self.camera)
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.cfg.shadows
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = self.cfg.reflection
        return self._renderer.render()

    def clip_frames(self, clip: Clip, on_frame: Callable[[int], None] | None = None) -> Iterator[np.ndarray]:
        """The clip's frames, overlay drawn; `on_frame(1)` after each."""
        azimuth = heading_deg(clip.qpos[0]) + self.cfg.azimuth_deg
        for f in range(clip.num_frames):
            yield draw_overlay(self.render(clip.qpos[f], azimuth), clip, f, self.cfg.meter_db)
            if on_frame:
                on_frame(1)


def recording_frames(recording: Recording, cfg: RenderConfig = RenderConfig(),
                     on_frame: Callable[[int], None] | None = None) -> Iterator[np.ndarray]:
    """The frames of every clip of `recording`, one after the other, overlay drawn; `on_frame(1)` after each."""
    with ClipRenderer(recording.model, cfg) as renderer:
        for clip in recording.clips:
            yield from renderer.clip_frames(clip, on_frame)


_GREEN, _YELLOW, _RED = np.array((60, 200, 80)), np.array((240, 200, 40)), np.array((230, 50, 40))


def meter_color(fraction: float) -> tuple[int, int, int]:
    """Green (empty) through yellow to red (full) for a fill fraction in [0, 1]."""
    f = min(max(fraction, 0.0), 1.0)
    rgb = _GREEN + (_YELLOW - _GREEN) * (f / 0.5) if f < 0.5 else _YELLOW + (_RED - _YELLOW) * ((f - 0.5) / 0.5)
    r, g, b = (int(c) for c in rgb)
    return r, g, b


def draw_overlay(image: np.ndarray, clip: Clip, f: int, meter_db: tuple[float, float]) -> np.ndarray:
    """Frame `f` of `clip` with its text panel (top left) and noise meter (bottom) drawn on."""
    height, width = image.shape[:2]
    scale = height / 360
    big = ImageFont.load_default(size=round(22 * scale))
    small = ImageFont.load_default(size=round(15 * scale))
    canvas = Image.fromarray(image).convert("RGBA")
    layer = Image.new("RGBA", canvas.size, (0, 0, 0, 0))
    draw = ImageDraw.Draw(layer)
    pad = round(10 * scale)
    fell = clip.fell_at_s is not None and clip.time_s[f] >= clip.fell_at_s
    knob = "unconstrained" if clip.epsilon >= 1.0 else "quietest" if clip.epsilon <= 0.0 else "constrained"
    lines = [(f"epsilon = {clip.epsilon:.2f}  ({knob})", big),
             (f"vx command {clip.vx_command:.2f} m/s, measured {clip.speed[f]:.2f} m/s", small),
             (f"t = {clip.time_s[f]:.1f} s" + (f"   FELL at {clip.fell_at_s:.1f} s" if fell else ""), small)]
    line_h = [font.getbbox("Ag")[3] + round(6 * scale) for _, font in lines]
    panel_w = max(draw.textlength(text, font=font) for text, font in lines) + 2 * pad
    draw.rectangle((pad, pad, pad + panel_w, pad + sum(line_h) + pad), fill=(0, 0, 0, 150))
    y = 2 * pad
    for (text, font), h in zip(lines, line_h):
        draw.text((2 * pad, y), text, font=font, fill=(255, 255, 255, 255))
        y += h

    # Noise meter: a bar from meter_db[0] (empty) to meter_db[1] (full) dB, the values beside it.
    level, cost = clip.level_db[f], clip.cost[f]
    lo, hi = meter_db
    fraction = 0.0 if not math.isfinite(level) else (level - lo) / (hi - lo)
    bar_h, label_w = round(22 * scale), round(150 * scale)
    x0, y1 = pad + label_w, height - pad
    x1, y0 = width - pad - round(190 * scale), y1 - bar_h
    draw.rectangle((pad, y0 - pad // 2, width - pad, y1 + pad // 2), fill=(0, 0, 0, 150))
    draw.text((2 * pad, y0), f"noise ({clip.window_s:g} s)", font=small, fill=(255, 255, 255, 255))
    draw.rectangle((x0, y0, x1, y1), outline=(255, 255, 255, 255), width=max(1, round(scale)))
    fill_x = x0 + (x1 - x0) * min(max(fraction, 0.0), 1.0)
    if fill_x > x0 + 1:
        draw.rectangle((x0 + 1, y0 + 1, fill_x, y1 - 1), fill=(*meter_color(fraction), 255))
    value = f"{level:.1f} dB(A)" if math.isfinite(level) else "silent"
    draw.text((x1 + pad, y0), f"{value}, cost {cost:.2f}", font=small, fill=(255, 255, 255, 255))
    return np.asarray(Image.alpha_composite(canvas, layer).convert("RGB"))
