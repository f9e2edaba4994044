"""Real-time factor of the browser viewer (`quietpaw play --web`) on the shipped policy (docs/viewer.md).

The simulated seconds its loop advances per wall-clock second, with no page open and with the page open in
a headless Chromium on the same machine (software WebGL: the worst case; a remote user's browser renders on
their own machine).

    python benchmarks/web_rtf.py [--seconds 60] [--browser] [--fps 25]

Also prints the loop's capacity: the policy steps per second the session takes unpaced (physics, policy and
microphone of one step), i.e. the real-time factor the machine could reach with nothing else to do.
"""

from __future__ import annotations

import argparse
import shutil
import socket
import subprocess
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="wall-clock seconds measured (default 60)")
    parser.add_argument("--warmup", type=float, default=10.0, help="seconds left out at the start (default 10)")
    parser.add_argument("--browser", action="store_true", help="keep the page open in a headless Chromium")
    parser.add_argument("--fps", type=float, default=25.0, help="robot poses sent per second (default 25)")
    args = parser.parse_args()

    import torch

    from quietpaw.demo import SHIPPED_POLICY
    from quietpaw.demo.play import PlaySession
    from quietpaw.demo.policies import load_play_policy
    from quietpaw.demo.web import WebConfig, serve

    torch.set_num_threads(1)
    policy = load_play_policy(ROOT / SHIPPED_POLICY)
    session = PlaySession(policy, epsilon=1.0, vx=1.0)
    t = time.perf_counter()
    for _ in range(250):
        session.step()
    capacity = 250 * session.dt / (time.perf_counter() - t)
    session.restart()

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    stop, result, browser = threading.Event(), {}, []

    def measure(url: str) -> None:
        def run() -> None:
            if args.browser:
                browser.append(subprocess.Popen(
                    [shutil.which("chromium"), "--headless", "--no-sandbox", "--disable-gpu",
                     "--enable-unsafe-swiftshader", "--no-first-run", "--disable-background-networking",
                     "--window-size=1280,800", f"--user-data-dir={tempfile.mkdtemp()}", url],
                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
            time.sleep(args.warmup)
            w0, s0 = time.perf_counter(), session.clock_s
            time.sleep(args.seconds)
            result["rtf"] = (session.clock_s - s0) / (time.perf_counter() - w0)
            stop.set()
        threading.Thread(target=run, daemon=True).start()

    try:
        serve(session, WebConfig(host="127.0.0.1", port=port, frame_hz=args.fps), stop, on_ready=measure)
    finally:
        session.close()
        for proc in browser:
            proc.terminate()
            proc.wait()
    page = "page open in headless Chromium" if args.browser else "no page open"
    print(f"capacity {capacity:.2f}x real time (unpaced steps); served at {args.fps:g} fps, {page}: "
          f"real-time factor {result['rtf']:.3f} over {args.seconds:g} s")


if __name__ == "__main__":
    main()
