"""`quietpaw play --web` in a real headless browser (Debian's Chromium through Playwright) on the shipped
policy: the robot drawn and moving, the noise meter following epsilon, the speed following vx, reset, no
request leaving the server; bad input refused in one line before any server socket; clean stops."""

import dataclasses
import io
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from quietpaw.cli import main
from quietpaw.demo import SHIPPED_POLICY

ROOT = Path(__file__).resolve().parents[1]
POLICY = ROOT / SHIPPED_POLICY
CLI = [sys.executable, "-c", "import sys; from quietpaw.cli import main; sys.exit(main())"]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--disable-quic",
                 "--no-first-run", "--disable-background-networking", "--disable-component-update", "--disable-sync"]
VIEW = {"width": 960, "height": 720}
SCENE_CLIP = {"x": 100, "y": 180, "width": 480, "height": 400}  # around the trunk, clear of the panel and toasts


def browser_missing() -> str | None:
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "Playwright is not installed (pip install -e '.[test]')"
    if CHROMIUM is None:
        return "no Chromium on this machine (Debian: apt-get install chromium)"
    return None


BROWSER_REASON = browser_missing()
needs_browser = pytest.mark.skipif(BROWSER_REASON is not None, reason=f"no headless browser: {BROWSER_REASON}")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def in_use(port: int) -> bool:
    """Whether something listens on 127.0.0.1:`port` (a bind probe: no connection to it)."""
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return True
        return False


def spawn_viewer(port: int, *extra: str) -> subprocess.Popen:
    """`quietpaw play --web` on the shipped policy, started."""
    return subprocess.Popen([*CLI, "play", str(POLICY), "--web", "--port", str(port), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT)


def await_serving(proc: subprocess.Popen, port: int) -> subprocess.Popen:
    """`proc` once it serves (its output read up to that line)."""
    lines = []
    for line in proc.stdout:
        lines.append(line)
        if line.startswith("serving "):
            assert line.strip() == f"serving http://127.0.0.1:{port} (Ctrl-C stops)"
            return proc
    raise AssertionError(f"the viewer never served: {''.join(lines)}")


def stop_viewer(proc: subprocess.Popen, sig: int, port: int) -> None:
    proc.send_signal(sig)
    out, _ = proc.communicate(timeout=20)
    assert proc.returncode == 0, out
    assert out.strip().splitlines()[-1] == "stopped" and "Traceback" not in out
    assert not in_use(port)


# ---------------------------------------------------------------- bad input, before any socket


@pytest.fixture
def no_server(monkeypatch):
    """Fails the test if the server would be started."""
    import viser

    def refuse(*args, **kwargs):
        raise AssertionError("a server socket was opened")

    monkeypatch.setattr(viser, "ViserServer", refuse)


@pytest.mark.parametrize("args, message", [
    (["missing-dir"], "policy missing-dir does not exist"),
    ([str(POLICY), "--port", "70000"], "--port 70000: expected a TCP port number in 1..65535"),
    ([str(POLICY), "--port", "0"], "--port 0: expected a TCP port number"),
    ([str(POLICY), "--host", "256.1.2.3"], "--host '256.1.2.3': not an IP address or a name"),
    ([str(POLICY), "--host", "192.0.2.7"], "--host 192.0.2.7: not an address of this machine"),  # TEST-NET-1
    ([str(POLICY), "--host", ""], "--host '': empty; expected e.g. 127.0.0.1 (this machine only"),
    ([str(POLICY), "--fps", "0"], "--fps = 0.0: expected a positive number"),
])
def test_bad_dir_port_and_host_are_refused_in_one_line(no_server, capsys, args, message):
    port = ["--port", str(free_port())] if "--port" not in args else []
    assert main(["play", *args, "--web", *port]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"quietpaw play: error: {message}") and err.count("\n") == 1


def test_a_busy_port_is_refused_in_one_line(no_server, capsys):
    with socket.socket() as other:  # another viewer, or anything else, listening there
        other.bind(("127.0.0.1", 0))
        other.listen()
        port = other.getsockname()[1]
        t = time.perf_counter()
        assert main(["play", str(POLICY), "--web", "--port", str(port)]) == 2
        assert time.perf_counter() - t < 2.0  # said before the policy loads
    err = capsys.readouterr().err
    assert err == f"quietpaw play: error: --port {port}: already in use on 127.0.0.1 (another viewer?); stop it " \
                  "or choose another --port\n"


# ---------------------------------------------------------------- the session and scene behind the page


def test_requests_change_the_session_between_steps_and_a_new_floor_is_heard_afresh():
    from quietpaw.demo.play import PlaySession
    from quietpaw.demo.policies import load_play_policy

    session = PlaySession(load_play_policy(POLICY), epsilon=1.0, vx=1.0)
    try:
        for _ in range(60):
            session.step()
        hard = session.level_db
        session.request(epsilon=-3.0, vx=9.0, vy=0.2, surface="carpet")  # clamped to [0, 1] and the trained range
        assert session.epsilon == 1.0 and session.surface == "hard"  # queued, not yet applied
        session.step()
        assert session.epsilon == 0.0 and session.vx == session.vx_range[1] and session.vy == 0.2
        assert session.env.commands[0, :2].tolist() == pytest.approx([session.vx_range[1], 0.2])
        assert session.surface == "carpet" and session.level_db is None  # no whole window on carpet yet
        session.request(vx=1.0, epsilon=1.0)
        for _ in range(60):
            session.step()
        assert session.level_db < hard - 20  # the carpet absorbs
        session.request(restart=True)
        session.step()
        assert session.time_s == pytest.approx(session.dt) and session.level_db is None
        with pytest.raises(ValueError, match="speed"):
            session.request(speed=1.0)
        with pytest.raises(ValueError, match="'lava' is not one of"):
            session.request(surface="lava")
    finally:
        session.close()


def test_rough_ground_is_drawn_where_the_robot_walks():
    from quietpaw.demo.play import PlaySession
    from quietpaw.demo.policies import load_play_policy
    from quietpaw.demo.web import heightfield_patch

    policy = load_play_policy(POLICY)
    rough = dataclasses.replace(policy, env=dataclasses.replace(policy.env, terrain="rough"))
    session = PlaySession(rough, epsilon=1.0, vx=1.0)  # episodes as trained: the field bounds them
    try:
        for _ in range(100):
            session.step()
        assert session.falls == 0 and session.time_s == pytest.approx(2.0)
        base = session.env.engine.state().base_pos[0]
        vertices, faces = heightfield_patch(session.model(), base[:2], 4.0)
        assert np.abs(vertices[:, :2] - base[:2]).max() <= 2.0 + 1e-6 and len(vertices) > 1000
        assert faces.max() < len(vertices) and len(faces) == 2 * (np.sqrt(len(vertices)) - 1) ** 2
        ground = session.env.engine.ground_height(vertices[:, :2].astype(np.float64))
        assert np.abs(vertices[:, 2] - ground).max() < 1e-4  # the drawn field is the simulated one
        assert np.ptp(vertices[:, 2]) > 0.02  # and it is rough
    finally:
        session.close()


def test_meshes_are_simplified_without_moving_them():
    from scipy.spatial import ConvexHull

    from quietpaw.demo.web import simplified

    rng = np.random.default_rng(0)
    theta, phi = rng.uniform(0, 2 * np.pi, 4000), np.arccos(rng.uniform(-1, 1, 4000))
    sphere = np.stack([np.sin(phi) * np.cos(theta), np.sin(phi) * np.sin(theta), np.cos(phi)], 1) * 0.05
    hull = ConvexHull(sphere)
    faces = hull.simplices.copy()
    inward = np.einsum("ij,ij->i", np.cross(sphere[faces[:, 1]] - sphere[faces[:, 0]],
                                            sphere[faces[:, 2]] - sphere[faces[:, 0]]), sphere[faces[:, 0]]) < 0
    faces[inward] = faces[inward][:, ::-1]  # outward winding
    vertices, tri = simplified(sphere, faces, 0.01)
    assert len(tri) < len(faces) / 4
    assert np.abs(np.linalg.norm(vertices, axis=1) - 0.05).max() < 0.01  # still the sphere
    normals = np.cross(vertices[tri[:, 1]] - vertices[tri[:, 0]], vertices[tri[:, 2]] - vertices[tri[:, 0]])
    assert (np.einsum("ij,ij->i", normals, vertices[tri[:, 0]]) > 0).mean() > 0.95  # winding kept


# ---------------------------------------------------------------- the page


METER_JS = "() => { const e = document.querySelector('.qp-meter'); return e ? Object.assign({}, e.dataset) : null; }"


class Page:
    """The viewer's page in a headless Chromium, with every request it made."""

    def __init__(self, playwright, user_dir: str) -> None:
        self.context = playwright.chromium.launch_persistent_context(
            user_dir, executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True, viewport=VIEW)
        self.page = self.context.new_page()
        self.requests: list[str] = []
        self.page.on("request", lambda request: self.requests.append(request.url))

    def open(self, port: int) -> None:
        self.page.goto(f"http://127.0.0.1:{port}/")
        self.page.wait_for_selector(".qp-meter", timeout=60_000)

    def meter(self) -> dict:
        # Read in one call of the page's own thread: the viewer replaces the meter's element as it updates it, and
        # a locator that resolves the element first and evaluates on it second can lose that race every time
        # on a loaded machine (30 s of retries seen).
        end = time.monotonic() + 30
        while (data := self.page.evaluate(METER_JS)) is None:
            assert time.monotonic() < end, "the page has had no meter for 30 s"
            time.sleep(0.05)
        return {k: (float(v) if v not in ("", "hard", "wood", "rubber", "carpet") else v) for k, v in data.items()}

    def wait(self, until, timeout_s: float, what: str) -> dict:
        """Poll the meter until `until(meter)`; the meter that met it."""
        end = time.monotonic() + timeout_s
        while True:
            meter = self.meter()
            if until(meter):
                return meter
            assert time.monotonic() < end, f"{what} not within {timeout_s:g} s: {meter}"
            time.sleep(0.25)

    def robot_pixels(self) -> np.ndarray:
        """Mask of the pixels around the trunk in the Go2's blue-grey (its shell and legs); the hard floor,
        its grid and the sky are neutral grey or white."""
        from PIL import Image

        shot = np.asarray(Image.open(io.BytesIO(self.page.screenshot(clip=SCENE_CLIP))).convert("RGB"))
        return shot[..., 2].astype(int) - shot[..., 0].astype(int) > 12

    def at_rest(self, timeout_s: float) -> np.ndarray:
        """The robot's pixels once two views 0.3 s apart are the same."""
        end, last = time.monotonic() + timeout_s, self.robot_pixels()
        while True:
            time.sleep(0.3)
            now = self.robot_pixels()
            if (now ^ last).sum() == 0:
                return now
            assert time.monotonic() < end, f"the view never came to rest within {timeout_s:g} s"
            last = now

    def slider(self, index: int, key: str) -> None:
        """Press `key` on the `index`-th slider's thumb (0 epsilon, 1 vx, 2 vy, 3 yaw rate)."""
        self.page.get_by_role("slider").nth(index).press(key)

    def type_into(self, index: int, value: float) -> None:
        """Type `value` into the number box beside the `index`-th slider."""
        box = self.page.locator("input[inputmode=decimal]").nth(index)
        box.fill(str(value))
        box.press("Enter")


@pytest.mark.slow
@needs_browser
def test_the_page_shows_and_steers_the_shipped_policy(tmp_path):
    from playwright.sync_api import sync_playwright

    port = free_port()
    viewer = spawn_viewer(port, "--epsilon", "1", "--vx", "1.0", "--fps", "10")  # software WebGL: spare the CPU
    try:
        with sync_playwright() as pw, tempfile.TemporaryDirectory() as user_dir:
            page = Page(pw, user_dir)  # the browser starts while the viewer loads
            await_serving(viewer, port)
            page.open(port)
            page.wait(lambda m: m["level"] != "" and m["time"] > 2.0, 30, "a whole level window")

            # the robot is drawn, and moves while running only
            first = page.robot_pixels()
            assert first.sum() > 1000, "no robot drawn around the trunk"
            time.sleep(0.5)
            assert (page.robot_pixels() ^ first).sum() > 100, "the robot does not move"
            page.page.get_by_role("button", name="Pause").click()
            page.wait(lambda m: m["paused"] == 1, 15, "pause")
            still = page.at_rest(10)  # the last poses sent before the pause drawn
            time.sleep(0.6)
            assert (page.robot_pixels() ^ still).sum() == 0, "the robot moves while paused"
            page.page.get_by_role("button", name="Resume").click()
            page.wait(lambda m: m["paused"] == 0, 15, "resume")

            # epsilon 1 -> 0: the meter drops by 5 dB(A) or more within 10 s
            loud = page.wait(lambda m: m["level"] != "", 15, "a level")
            page.slider(0, "Home")
            changed = page.wait(lambda m: m["epsilon"] == 0.0, 15, "epsilon 0")
            quiet = page.wait(lambda m: m["level"] != "" and m["level"] <= loud["level"] - 5.0, 10,
                              f"a 5 dB(A) drop from {loud['level']:.1f} dB(A)")
            assert quiet["time"] - changed["time"] <= 10.0 and quiet["cost"] < loud["cost"]  # simulated time too
            page.slider(0, "End")

            # vx 1.0 -> 0.3 m/s: the measured speed follows
            page.wait(lambda m: m["epsilon"] == 1.0 and m["vx"] > 0.85, 15, "walking at ~1 m/s")
            page.type_into(1, 0.3)
            page.wait(lambda m: m["vxCommand"] == 0.3, 15, "the vx command 0.3 m/s")
            page.wait(lambda m: abs(m["vx"] - 0.3) < 0.15, 15, "slowing to 0.3 m/s")

            # reset: a fresh episode, and the page goes on working
            page.page.get_by_role("button", name="Reset").click()
            page.wait(lambda m: m["time"] < 1.5, 15, "a fresh episode")
            hard = page.wait(lambda m: m["time"] > 1.5 and m["level"] != "", 15, "the level after a reset")
            assert abs(hard["vx"] - 0.3) < 0.15 and hard["falls"] == 0 and hard["rtf"] > 0.5
            moving = page.robot_pixels()
            time.sleep(0.5)
            assert (page.robot_pixels() ^ moving).sum() > 100, "the robot does not move after a reset"

            # the floor: carpet reads far quieter than the hard floor under the same gait
            page.page.get_by_role("combobox").last.click()
            page.page.get_by_role("option", name="carpet").click()
            page.wait(lambda m: m["surface"] == "carpet" and m["level"] != "" and m["level"] < hard["level"] - 10,
                      15, "a quieter reading on carpet")

            # offline: every request went to the viewer itself
            origin = f"http://127.0.0.1:{port}"
            assert [u for u in page.requests if not u.startswith((origin, f"blob:{origin}", "data:"))] == []
            close = page.page.locator(".mantine-Notification-closeButton")  # the software-WebGL notice
            if close.count():
                close.first.click()
            page.page.screenshot(path=tmp_path / "viewer.png")
            if os.environ.get("QUIETPAW_VIEWER_SCREENSHOT"):  # docs/viewer.png is taken so
                shutil.copyfile(tmp_path / "viewer.png", os.environ["QUIETPAW_VIEWER_SCREENSHOT"])
            page.context.close()
        stop_viewer(viewer, signal.SIGTERM, port)
    finally:
        if viewer.poll() is None:
            viewer.kill()
            viewer.wait()


@pytest.mark.slow
def test_a_second_viewer_on_its_port_is_refused_and_ctrl_c_stops_the_first(capsys):
    port = free_port()
    viewer = await_serving(spawn_viewer(port), port)
    try:
        assert in_use(port)
        assert main(["play", str(POLICY), "--web", "--port", str(port)]) == 2
        assert capsys.readouterr().err == f"quietpaw play: error: --port {port}: already in use on 127.0.0.1 " \
                                          "(another viewer?); stop it or choose another --port\n"
        stop_viewer(viewer, signal.SIGINT, port)
    finally:
        if viewer.poll() is None:
            viewer.kill()
            viewer.wait()
