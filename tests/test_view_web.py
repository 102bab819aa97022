"""`calsim view --web`: the recording served to a real headless Chromium, and the 3-D view drawn.

In the slow set (`-m slow`; `.ci/run` runs it). Needs Debian's chromium. Without it the browser test is skipped and says why, unless
CALSIM_REQUIRE_BROWSER=1 (set by `.ci/run`, which installs chromium): then it fails.
The last screenshot is kept in test-artefacts/view-web.png (or $CALSIM_TEST_ARTEFACTS).
"""

import io
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from calsim.cli.calibrate_cmd import execute_run

from chromium import Chromium, require_chromium

REPO = Path(__file__).resolve().parent.parent
ARTEFACTS = Path(os.environ.get("CALSIM_TEST_ARTEFACTS", REPO / "test-artefacts"))
# inside the 3-D view of the default layout (the left half, top three fifths), as fractions of the page
ARM_VIEW = (0.03, 0.10, 0.47, 0.55)  # x0, y0, x1, y1
MIN_COLOURED = 0.01  # fraction of the region drawn in saturated colour (arm, points, arrows; the UI is grey)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def coloured_fraction(png: bytes, region=ARM_VIEW) -> float:
    """Fraction of the region's pixels whose channels spread by more than 60 of 255 (not grey)."""
    from PIL import Image

    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    h, w, _ = rgb.shape
    x0, y0, x1, y1 = region
    part = rgb[int(y0 * h): int(y1 * h), int(x0 * w): int(x1 * w)]
    return float(((part.max(axis=2) - part.min(axis=2)) > 60).mean())


def test_blank_page_is_not_coloured():
    from PIL import Image

    buf = io.BytesIO()
    Image.new("RGB", (400, 300), (13, 16, 17)).save(buf, format="PNG")
    assert coloured_fraction(buf.getvalue()) == 0.0


@pytest.mark.slow  # headless Chromium renders the viewer on the CPU (SwiftShader): 20-35 s; .ci/run requires it
def test_web_viewer_shows_the_arm(tmp_path):
    chromium = require_chromium()
    folder = tmp_path / "run"
    execute_run(folder, quiet=True, echo=False)
    web, grpc = free_port(), free_port()
    env = dict(os.environ, HOME=str(tmp_path))  # the rerun CLI writes analytics config under HOME
    server = subprocess.Popen(
        [sys.executable, "-m", "calsim.cli.main", "view", "--web", str(folder / "run.rrd"), "--web-port", str(web), "--grpc-port", str(grpc)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, start_new_session=True,
    )
    try:
        line = server.stdout.readline()
        url = re.search(r"open (\S+)", line)
        assert url, line + server.stderr.read() if server.poll() is not None else line
        url = url.group(1)
        assert url.startswith(f"http://127.0.0.1:{web}/") and "renderer=webgl" in url
        ARTEFACTS.mkdir(parents=True, exist_ok=True)
        shot, fraction = b"", 0.0
        with Chromium(chromium, tmp_path / "profile") as browser:
            # The wasm viewer takes 10-40 s to start on a busy 2-core machine; once in three CI runs
            # its stream stalled with the points drawn and no arm (22 s latency shown): the page is
            # then opened once more, and the arm must appear in that second viewer.
            for attempt in range(2):
                browser.open(url)
                deadline = time.monotonic() + 90
                drawn = 0  # consecutive screenshots with the arm drawn: two, 3 s apart, so the layout has settled
                while time.monotonic() < deadline and drawn < 2:
                    time.sleep(3)
                    shot = browser.screenshot()
                    fraction = coloured_fraction(shot)
                    drawn = drawn + 1 if fraction >= MIN_COLOURED else 0
                if drawn == 2:
                    break
        (ARTEFACTS / "view-web.png").write_bytes(shot)
        assert fraction >= MIN_COLOURED, f"3-D view looks blank ({fraction:.4f} coloured); see {ARTEFACTS / 'view-web.png'}"
    finally:
        os.killpg(server.pid, signal.SIGTERM)  # calsim and the rerun server it started
        server.wait(timeout=20)
