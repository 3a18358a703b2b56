"""Serve a session with the Rerun web viewer on 127.0.0.1 and screenshot it with headless Chromium.

Two modes:

* default (live): a demo session (the short-period LOES simulator + ``core.identify``, five
  maneuvers whose closed-loop poles move from the open-loop ζ = 0.80, ωn = 7.3 rad/s towards the
  target 0.7, 5.0 rad/s) is logged through ``RerunSink.open(serve_web=True)``, the path that
  ``groundtune tune --serve`` uses; the page is captured while the sink is still serving.
* ``--rrd FILE``: serve a saved recording with ``rerun --serve-web --bind 127.0.0.1 FILE``.

Needs Debian's ``chromium`` (``apt-get install chromium``) and the npm package ``playwright-core``
(``npm install playwright-core`` in a folder given by ``--playwright-dir``; by default one is
made in a temporary folder). Prints a JSON summary (PNG path, size, distinct colours).

Run::

    RERUN_ANALYTICS=0 .venv/bin/python scripts/screenshot_viewer.py --out docs/img/splane.png
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import socket
import subprocess
import sys
import tempfile
from pathlib import Path
from urllib.parse import quote

import numpy as np

from groundtune.core.excitation import ExcitationSpec, generate
from groundtune.core.identify import IdentifyOptions, identify
from groundtune.core.loes_sim import NoiseLevels, add_noise, simulate_loes
from groundtune.viz.rerun_sink import RerunSink, SinkLayout, start_web_server, stop_web_server

# (role, zeta, omega_n [rad/s]) of the demo maneuvers, and the gains flown in each
DEMO_SESSION = [
    ("baseline", 0.80, 7.30, (0.0, 0.0)),
    ("perturbation", 0.79, 7.05, (-0.02, 0.0)),
    ("perturbation", 0.84, 6.40, (0.0, 0.01)),
    ("update", 0.72, 5.30, (-0.03, 0.04)),
    ("update", 0.70, 5.02, (-0.038, 0.044)),
]
TARGET = (0.7, 5.0, 0.02)

_NODE_SCRIPT = r"""
const { chromium } = require('playwright-core');
(async () => {
  const [url, out, waitMs, width, height, exe] = process.argv.slice(2);
  const browser = await chromium.launch({ executablePath: exe, headless: true, args: [
    '--no-sandbox', '--disable-quic', '--no-first-run', '--disable-background-networking',
    '--disable-component-update', '--disable-sync', '--use-angle=swiftshader',
    '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist'] });
  const page = await browser.newPage({ viewport: { width: +width, height: +height } });
  await page.goto(url);
  await page.waitForTimeout(+waitMs);
  await page.screenshot({ path: out });
  await browser.close();
})().catch((err) => { console.error(err); process.exit(1); });
"""


def theta_for(zeta: float, omega_n: float, l_alpha: float = -1.5) -> np.ndarray:
    """LOES θ with closed-loop poles of (ζ, ωn): tr A = -2ζωn, det A = ωn², Lq = 1."""
    m_q = -2.0 * zeta * omega_n - l_alpha
    m_alpha = l_alpha * m_q - omega_n**2
    return np.array([l_alpha, 1.0, -0.1, m_alpha, m_q, -60.0])


def log_demo_session(sink: RerunSink, seed: int = 1) -> None:
    """Fly the demo maneuvers on the LOES simulator, identify them and log everything.

    The delay is estimated on maneuver 1 (zero gains) and held afterwards, as in the paper:
    with feedback in the elevator, stick -> elevator is no longer a pure delay.
    """
    rng = np.random.default_rng(seed)
    excitation = generate(ExcitationSpec("multisine", float(np.deg2rad(2.0)), 10.0), 0.02)
    sink.log_open_loop(identify(simulate_loes(theta_for(0.80, 7.30), 0.049, excitation)).loes.poles)
    sink.log_targets(*TARGET)
    options = IdentifyOptions()
    for index, (role, zeta, omega_n, gains) in enumerate(DEMO_SESSION, start=1):
        record = simulate_loes(theta_for(zeta, omega_n), 0.049, excitation, gains=gains)
        record = add_noise(record, NoiseLevels(), rng)
        record = dataclasses.replace(record, t_s=record.t_s + 20.0 * index)
        ident = identify(record, options)
        options = IdentifyOptions(tau_s=ident.delay.tau_s)
        sink.log_gains(index, ["k_alpha", "k_q"], gains, [0.01, 0.004], t_s=20.0 * index)
        sink.log_maneuver(index, role, record, ident)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def playwright_dir(given: Path | None) -> Path:
    """A folder with node_modules/playwright-core (installed with npm into a temp folder)."""
    if given is not None:
        return given
    folder = Path(tempfile.mkdtemp(prefix="groundtune_pw_"))
    subprocess.run(
        ["npm", "install", "--no-audit", "--no-fund", "playwright-core"],
        cwd=folder,
        check=True,
        capture_output=True,
        timeout=300,
    )
    return folder


def screenshot(url: str, out: Path, args: argparse.Namespace) -> None:
    """Open ``url`` in headless Chromium, wait, and write a PNG to ``out``."""
    folder = playwright_dir(args.playwright_dir)
    script = folder / "shot.js"
    script.write_text(_NODE_SCRIPT)
    width, height = args.size.split("x")
    cmd = [
        "node",
        str(script),
        url,
        str(out),
        str(int(1000 * args.wait_s)),
        width,
        height,
        args.chromium,
    ]
    subprocess.run(cmd, cwd=folder, check=True, timeout=args.wait_s + 120)


def image_summary(path: Path) -> dict[str, object]:
    """Size and number of distinct colours of a PNG (a blank page has a handful)."""
    import matplotlib.image as mpimg

    img = mpimg.imread(path)
    rgb = (255 * img[..., :3]).astype(np.uint8).reshape(-1, 3)
    colours = len(np.unique(rgb, axis=0))
    return {"png": str(path), "width": img.shape[1], "height": img.shape[0], "colours": colours}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rrd", type=Path, help="serve this recording instead of a live demo")
    parser.add_argument("--out", type=Path, default=Path("groundtune_viewer.png"))
    parser.add_argument("--save-rrd", type=Path, help="live mode: also save the demo to .rrd")
    parser.add_argument("--wait-s", type=float, default=20.0, help="time to let the page load")
    parser.add_argument("--size", default="1600x1000", help="viewport WIDTHxHEIGHT [px]")
    parser.add_argument("--chromium", default="/usr/bin/chromium")
    parser.add_argument("--playwright-dir", type=Path, help="folder with playwright-core")
    args = parser.parse_args()
    os.environ.setdefault("RERUN_ANALYTICS", "0")
    grpc_port, web_port = free_port(), free_port()
    if args.rrd is not None:
        server = start_web_server(grpc_port, web_port, args.rrd)
        proxy = quote(f"rerun+http://127.0.0.1:{grpc_port}/proxy", safe="")
        try:
            screenshot(f"http://127.0.0.1:{web_port}/?url={proxy}", args.out, args)
        finally:
            stop_web_server(server)
    else:
        with RerunSink(SinkLayout(target=TARGET)) as sink:
            sink.open(
                "groundtune_demo",
                rrd_path=args.save_rrd,
                serve_web=True,
                grpc_port=grpc_port,
                web_port=web_port,
            )
            log_demo_session(sink)
            sink.rec.flush()
            assert sink.web_url is not None
            screenshot(sink.web_url, args.out, args)
    print(json.dumps(image_summary(args.out)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
