"""`quietpaw play --web` (SPEC Sec. 1, job 3; paper Sec. III-B: epsilon is an input changed at run time):
a `PlaySession` watched and steered from a browser.

The page is viser's, whose client ships inside its wheel (nothing is fetched from elsewhere): the
Go2's visual meshes posed from the simulation `frame_hz` times a second, the view following the trunk
(the world is shifted under it), sliders for epsilon and the velocity command, pause and reset, the
floor (its colour and the microphone's surface), a noise meter (the simulated microphone's dB(A) over
the last second and c_hat, SPEC Sec. 2 and 5), the real-time factor, and a plot of level and epsilon
over the last `plot_s` seconds. On rough ground a patch of the heightfield around the robot is drawn.
Physics and policy run in the calling thread at real time and never run to catch up: a machine that
cannot keep up runs slower, and the meter says so.
"""

from __future__ import annotations

import contextlib
import errno
import io
import logging
import math
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass

import mujoco
import numpy as np

from quietpaw.audio.synth import SURFACES
from quietpaw.config import ConfigError
from quietpaw.demo.play import COST_WINDOW_S, PlaySession, format_level
from quietpaw.validate import positive

FLOOR_RGB = {"hard": (205, 205, 200), "wood": (190, 150, 110), "rubber": (110, 110, 115), "carpet": (150, 160, 190)}
VISUAL_GROUP = 2  # the menagerie Go2's visual meshes (collision geoms are group 3)
PATCH_M, PATCH_RECENTRE_M = 8.0, 2.0  # rough ground: side of the drawn heightfield patch; redrawn this far off
SLOW_RTF = 0.9  # below this real-time factor the meter warns


@dataclass
class WebConfig:
    """Where the page is served and how often it is refreshed."""

    host: str  # 127.0.0.1: this machine only; 0.0.0.0 serves every network interface (docs/viewer.md)
    port: int
    frame_hz: float = 25.0  # robot poses sent per second (--fps)
    meter_hz: float = 5.0  # meter and plot refreshes per second
    plot_s: float = 20.0  # history shown in the plot, s
    mesh_cell_m: float = 0.008  # the robot's meshes are simplified to this grid (398k triangles -> 34k), m

    def __post_init__(self) -> None:
        for name in ("frame_hz", "meter_hz", "plot_s", "mesh_cell_m"):
            positive("--fps" if name == "frame_hz" else f"WebConfig.{name}", getattr(self, name))


def require_viser() -> None:
    """ConfigError, in one line, where the page's library is not installed."""
    try:
        import viser  # noqa: F401
    except ImportError:
        raise ConfigError("--web needs the viser package: pip install -e '.[web]'") from None


def busy(host: str, port: int) -> OSError:
    return OSError(f"--port {port}: already in use on {host} (another viewer?); stop it or choose another --port")


def check_address(host: str, port: int) -> None:
    """ValueError or OSError, in one line, unless a viewer can listen on `host`:`port`; opens no server
    socket (each address is bound once by a probe, closed at once, as the server will bind it)."""
    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise ValueError(f"--port {port!r}: expected a TCP port number in 1..65535")
    hint = "expected e.g. 127.0.0.1 (this machine only, the default) or 0.0.0.0 (every interface)"
    if not host or not host.strip():
        raise ValueError(f"--host {host!r}: empty; {hint}")
    try:
        addresses = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except (socket.gaierror, UnicodeError):
        raise ValueError(f"--host {host!r}: not an IP address or a name this machine resolves; {hint}") from None
    for family, kind, proto, _, address in addresses:
        with socket.socket(family, kind, proto) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server's own socket
            try:
                probe.bind(address)
            except OSError as exc:
                if exc.errno == errno.EADDRINUSE:
                    raise busy(host, port) from None
                if exc.errno == errno.EADDRNOTAVAIL:
                    raise ValueError(f"--host {host}: not an address of this machine; {hint}") from None
                if exc.errno == errno.EACCES:
                    raise ValueError(f"--port {port}: not allowed on {host} (ports below 1024 need root); "
                                     "choose one from 1024 to 65535") from None
                raise OSError(f"cannot listen on {host}:{port}: {exc.strerror}") from None


def visual_geoms(model: mujoco.MjModel) -> list[int]:
    """The mesh geoms drawn on the page: the visual group's."""
    return [g for g in range(model.ngeom)
            if model.geom_group[g] == VISUAL_GROUP and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH]


def simplified(vertices: np.ndarray, faces: np.ndarray, cell_m: float) -> tuple[np.ndarray, np.ndarray]:
    """A mesh with its vertices clustered on a `cell_m` grid (each cluster at its mean; the triangles that
    collapse, and duplicates, dropped; the others keep their winding)."""
    _, cluster, counts = np.unique(np.floor(vertices / cell_m).astype(np.int64), axis=0, return_inverse=True,
                                   return_counts=True)
    cluster = cluster.ravel()
    merged = np.zeros((len(counts), 3))
    np.add.at(merged, cluster, vertices)
    tri = cluster[faces]
    tri = tri[(tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])]
    _, first = np.unique(np.sort(tri, axis=1), axis=0, return_index=True)
    return (merged / counts[:, None]).astype(np.float32), tri[np.sort(first)].astype(np.uint32)


def geom_rgb(model: mujoco.MjModel, g: int) -> tuple[int, int, int]:
    rgba = model.mat_rgba[model.geom_matid[g]] if model.geom_matid[g] >= 0 else model.geom_rgba[g]
    return tuple(int(round(255 * c)) for c in rgba[:3])


def heightfield_patch(model: mujoco.MjModel, centre_xy: np.ndarray, side_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3), faces (F, 3)) of the floor's heightfield over a `side_m` square around
    `centre_xy`, in world coordinates (the field's own grid, clipped to the field)."""
    g = next(g for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_HFIELD)
    h = model.geom_dataid[g]
    nrow, ncol = model.hfield_nrow[h], model.hfield_ncol[h]
    rx, ry, top, _ = model.hfield_size[h]
    heights = model.hfield_data[model.hfield_adr[h]:model.hfield_adr[h] + nrow * ncol].reshape(nrow, ncol)
    origin = model.geom_pos[g]
    cols = np.flatnonzero(np.abs(np.linspace(-rx, rx, ncol) + origin[0] - centre_xy[0]) <= side_m / 2)
    rows = np.flatnonzero(np.abs(np.linspace(-ry, ry, nrow) + origin[1] - centre_xy[1]) <= side_m / 2)
    x = np.linspace(-rx, rx, ncol)[cols] + origin[0]
    y = np.linspace(-ry, ry, nrow)[rows] + origin[1]
    xx, yy = np.meshgrid(x, y)
    zz = origin[2] + top * heights[np.ix_(rows, cols)]
    vertices = np.stack([xx, yy, zz], axis=-1).reshape(-1, 3)
    i = (np.arange(len(rows) - 1)[:, None] * len(cols) + np.arange(len(cols) - 1)[None, :]).ravel()
    n = len(cols)
    faces = np.concatenate([np.stack([i, i + 1, i + n], 1), np.stack([i + 1, i + n + 1, i + n], 1)])
    return vertices.astype(np.float32), faces.astype(np.uint32)


def meter_html(session: PlaySession, rtf: float | None) -> str:
    """The noise meter: level, c_hat, speed and real-time factor, with data-* attributes to read them by."""
    level = session.level_db
    shown = format_level(level)
    value = "" if level is None else f"{level:.2f}"
    fill = 0.0 if level is None or not math.isfinite(level) else min(max((level - 30.0) / 70.0, 0.0), 1.0)
    speed = float(np.hypot(*session.measured_velocity()[:2]))
    if session.paused:
        pace, colour = "paused", "#666"
    elif rtf is None:
        pace, colour = "real-time factor: measuring", "#666"
    elif rtf < SLOW_RTF:
        pace, colour = f"this machine cannot keep up: {rtf:.2f}&times; real time", "#c0392b"
    else:
        pace, colour = f"real-time factor {rtf:.2f}", "#2e7d32"
    return (f'<div class="qp-meter" data-level="{value}" data-cost="{session.recent_cost:.4f}" '
            f'data-epsilon="{session.epsilon:.3f}" data-vx-command="{session.vx:.3f}" '
            f'data-vx="{session.measured_vx():.3f}" data-time="{session.time_s:.2f}" data-falls="{session.falls}" '
            f'data-rtf="{"" if rtf is None else f"{rtf:.3f}"}" data-paused="{int(session.paused)}" '
            f'data-surface="{session.surface}" style="font-family:sans-serif;padding:4px 0">'
            f'<div style="font-size:26px;font-weight:600">{shown}</div>'
            f'<div style="height:8px;background:#ddd;border-radius:4px"><div style="height:8px;width:'
            f'{100 * fill:.0f}%;background:#e67e22;border-radius:4px"></div></div>'
            f'<div style="font-size:12px;margin-top:4px">simulated microphone on the trunk, '
            f'last {COST_WINDOW_S:g} s, {session.surface} floor<br>'
            f'&#265; ({COST_WINDOW_S:g} s) {session.recent_cost:.3f} &middot; '
            f'speed {speed:.2f} m/s &middot; t {session.time_s:.1f} s &middot; falls {session.falls}</div>'
            f'<div style="font-size:12px;color:{colour}">{pace}</div></div>')


class WebPage:
    """The page of one session on a running viser server: scene, controls, meter and plot."""

    def __init__(self, server, session: PlaySession, cfg: WebConfig) -> None:
        self.server, self.session, self.cfg = server, session, cfg
        model = session.model()
        self.model, self.data = model, mujoco.MjData(model)
        self.trunk = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "base")
        self.rough = any(model.geom_type[g] == mujoco.mjtGeom.mjGEOM_HFIELD for g in range(model.ngeom))
        scene = server.scene
        scene.set_up_direction("+z")
        scene.configure_default_lights(cast_shadow=False)  # nothing casts one: no shadow pass to render
        server.initial_camera.position = (1.0, -1.1, 0.6)  # beside and behind the trunk, which the view follows
        server.initial_camera.look_at = (0.0, 0.0, 0.2)
        self.world = scene.add_frame("/world", show_axes=False)
        self.floor = scene.add_grid("/world/floor", infinite_grid=True, cell_size=0.25, section_size=1.0,
                                    plane_color=FLOOR_RGB[session.surface], plane_opacity=0.0 if self.rough else 1.0)
        self.patch_centre: np.ndarray | None = None
        self.bodies = {}
        for g in visual_geoms(model):
            b, m = int(model.geom_bodyid[g]), model.geom_dataid[g]
            if b not in self.bodies:
                self.bodies[b] = scene.add_frame(f"/world/body{b}", show_axes=False)
            v0, f0 = model.mesh_vertadr[m], model.mesh_faceadr[m]
            vert, face = simplified(model.mesh_vert[v0:v0 + model.mesh_vertnum[m]],
                                    model.mesh_face[f0:f0 + model.mesh_facenum[m]], cfg.mesh_cell_m)
            scene.add_mesh_simple(f"/world/body{b}/geom{g}", vert, face, color=geom_rgb(model, g),
                                  position=model.geom_pos[g], wxyz=model.geom_quat[g], cast_shadow=False,
                                  receive_shadow=False)
        self._controls(session)
        self.history: deque[tuple[float, float, float]] = deque(maxlen=max(2, round(cfg.plot_s * cfg.meter_hz)))
        self.plot = server.gui.add_uplot(
            self._plot_data(), ({"label": "t (s)"}, {"label": "dB(A)", "stroke": "#e67e22", "scale": "dB"},
                                {"label": "epsilon", "stroke": "#1f77b4", "scale": "eps"}),
            title=f"level and epsilon, last {cfg.plot_s:g} s", height=170,
            scales={"x": {"time": False}, "eps": {"auto": False, "range": (-0.05, 1.05)}},
            axes=({}, {"scale": "dB"}, {"scale": "eps", "side": 1, "grid": {"show": False}}))
        self._pace: deque[tuple[float, float]] = deque()

    def _controls(self, session: PlaySession) -> None:
        gui = self.server.gui
        self.meter = gui.add_html(meter_html(session, None))
        sliders = (("epsilon", "epsilon", (0.0, 1.0), "noise knob: 1 any noise, 0 quietest"),
                   ("vx", "vx (m/s)", session.vx_range, "forward speed command"),
                   ("vy", "vy (m/s)", session.vy_range, "sideways speed command"),
                   ("yaw_rate", "yaw rate (rad/s)", session.yaw_range, "turn rate command, positive left"))
        for name, label, (lo, hi), hint in sliders:
            slider = gui.add_slider(label, float(lo), float(hi), 0.05, float(getattr(session, name)), hint=hint,
                                    disabled=name == "epsilon" and not session.policy.conditioned)
            slider.on_update(lambda event, name=name: session.request(**{name: event.target.value}))
        self.pause = gui.add_button("Pause")
        self.pause.on_click(lambda _: session.request(paused=not session.paused))
        gui.add_button("Reset").on_click(lambda _: session.request(restart=True))
        floor = gui.add_dropdown("floor", tuple(SURFACES), initial_value=session.surface,
                                 hint="the floor the microphone hears")
        floor.on_update(lambda event: session.request(surface=event.target.value))

    def _plot_data(self) -> tuple[np.ndarray, ...]:
        if not self.history:
            return np.zeros(1), np.zeros(1), np.zeros(1)
        t, level, eps = (np.array(column) for column in zip(*self.history))
        return t - t[-1], level, eps

    def draw(self) -> None:
        """Send the robot's pose (and, on rough ground, the patch of field under it)."""
        self.session.copy_state(self.data)
        base = self.data.xpos[self.trunk]
        with self.server.atomic():
            self.world.position = (-base[0], -base[1], 0.0)
            for b, frame in self.bodies.items():
                frame.position, frame.wxyz = self.data.xpos[b], self.data.xquat[b]
            if self.rough and (self.patch_centre is None
                               or np.hypot(*(base[:2] - self.patch_centre)) > PATCH_RECENTRE_M):
                self.patch_centre = base[:2].copy()
                vertices, faces = heightfield_patch(self.model, self.patch_centre, PATCH_M)
                self.server.scene.add_mesh_simple("/world/field", vertices, faces,
                                                  color=FLOOR_RGB[self.session.surface], flat_shading=True,
                                                  cast_shadow=False, receive_shadow=False)

    def refresh(self, wall_s: float) -> None:
        """Meter, plot, pause label and floor colour; `wall_s` (perf_counter) times the real-time factor."""
        session = self.session
        if session.paused:  # a pause is no slowness
            self._pace.clear()
        self._pace.append((wall_s, session.clock_s))
        while wall_s - self._pace[0][0] > 2.0:
            self._pace.popleft()
        (w0, s0), (w1, s1) = self._pace[0], self._pace[-1]
        rtf = (s1 - s0) / (w1 - w0) if w1 - w0 > 0.5 and s1 > s0 else None
        level = session.level_db
        if level is not None and math.isfinite(level):  # uPlot scales only finite data
            self.history.append((session.clock_s, level, session.epsilon))
        self.meter.content = meter_html(session, rtf)
        self.plot.data = self._plot_data()
        self.pause.label = "Resume" if session.paused else "Pause"
        rgb = FLOOR_RGB[session.surface]
        if tuple(self.floor.plane_color) != rgb:
            self.floor.plane_color = rgb
            self.patch_centre = None  # redrawn in the new colour

    def run(self, stop: threading.Event) -> None:
        """Step the session at real time until `stop` is set."""
        session, frame_s, meter_s = self.session, 1.0 / self.cfg.frame_hz, 1.0 / self.cfg.meter_hz
        deadline = next_frame = next_meter = time.perf_counter()
        while not stop.is_set():
            session.step()
            now = time.perf_counter()
            if now >= next_frame:
                self.draw()
                next_frame = now + frame_s
            if now >= next_meter:
                self.refresh(now)
                next_meter = now + meter_s
            deadline = max(deadline + session.dt, time.perf_counter() - session.dt)  # never run to catch up
            stop.wait(max(0.0, deadline - time.perf_counter()))


def serve(session: PlaySession, cfg: WebConfig, stop: threading.Event, on_ready=print) -> None:
    """Serve `session` at cfg.host:cfg.port until `stop` is set; `on_ready(url)` once it listens. The
    address is checked first (`check_address`); the server is stopped on the way out, whatever the way."""
    import viser

    check_address(cfg.host, cfg.port)
    logging.getLogger("websockets.server").setLevel(logging.CRITICAL)  # a port probe is worth no traceback
    with contextlib.redirect_stdout(io.StringIO()):  # viser's banner: `on_ready` says where the page is
        server = viser.ViserServer(host=cfg.host, port=cfg.port, label="QuietPaw", verbose=False)
    try:
        if server.get_port() != cfg.port:  # taken since the check: viser moved on to the next free port
            raise busy(cfg.host, cfg.port)
        # No public share link: the page stays where --host put it (viser's tunnel would reach out to its
        # relay server, and publish a viewer bound to 127.0.0.1).
        server.gui.configure_theme(show_share_button=False)
        server.request_share_url = lambda *args, **kwargs: None
        page = WebPage(server, session, cfg)
        host = f"[{cfg.host}]" if ":" in cfg.host else cfg.host
        on_ready(f"http://{host}:{cfg.port}")
        page.run(stop)
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()
