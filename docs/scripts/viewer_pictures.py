"""The pictures of docs/img/: each view of `calsim run`'s recording in Rerun's web viewer, headless Chromium.

    python docs/scripts/viewer_pictures.py [--out docs/img] [--wait 150]

Runs `calsim run` (defaults) once for the default layout and once for each view, its recording
then opening on that view alone (the same view objects as cli/recording.py's layout), serves each
recording with Rerun's web viewer (the command `calsim view --web` runs) and photographs it in
headless Chromium (tests/chromium.py, the browser test's driver) once the picture has settled (two
looks 10 s apart agree and show colour, after ``--wait`` seconds): the software-rendered viewer takes 45-200 s to
draw on a busy two-core machine.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import rerun.blueprint as rrb

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests"))

from chromium import Chromium, find_chromium  # noqa: E402

from calsim.cli import recording, recording_charts  # noqa: E402
from calsim.cli.calibrate_cmd import execute_run  # noqa: E402


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def single(view) -> rrb.Blueprint:
    return rrb.Blueprint(view, rrb.TimePanel(timeline="pose", state="collapsed"), *recording.PANELS)


# picture name -> the layout it shows, from what ``recording.blueprint`` is given (None: the default layout)
VIEWS = {
    "view-web": None,
    "view-errors-before": lambda method, names, mask, dependent: single(
        recording._series_view(f"errors before calibration, mm: {recording.ERROR_KEY}", ["errors/before/**"], legend=False)),
    "view-errors-after": lambda method, names, mask, dependent: single(
        recording._series_view(f"errors after calibration, mm: {recording.ERROR_KEY}", ["errors/after/**"], legend=False)),
    "view-convergence": lambda method, names, mask, dependent: single(rrb.BarChartView(
        origin=f"convergence/{method}/best_log10_bars", plot_legend=rrb.PlotLegend(visible=False), name="convergence: log10 of the best eq.(1) fitness (mm) per iteration")),
    **{picture: (lambda method, names, mask, dependent, group=group: single(recording_charts.named_bars_view(
        group, int(recording_charts.group_masks(names, mask, dependent)[group].sum()))))
       for picture, group in (("view-params-lengths", "lengths_mm"), ("view-params-angles", "angles_mrad"),
                              ("view-params-not-identifiable", "not_identifiable"))},
}


def run_with_layout(folder: Path, layout) -> None:
    """``calsim run`` (defaults) into ``folder``, its recording opening on ``layout`` (None: the default one)."""
    original = recording.blueprint

    def patched(kind="run", method=None, names=(), length_mask=None, dependent=frozenset()):
        if layout is None or kind != "run" or method is None:
            return original(kind, method, names, length_mask, dependent)
        return layout(method, names, length_mask, dependent)

    recording.blueprint = patched
    try:
        execute_run(folder, quiet=True, echo=False)
    finally:
        recording.blueprint = original


def same_picture(a: bytes, b: bytes) -> bool:
    """Equal pixels but for the status bar (its latency counter ticks)."""
    import io

    import numpy as np
    from PIL import Image

    pa, pb = (np.asarray(Image.open(io.BytesIO(x)).convert("RGB")).astype(int) for x in (a, b))
    return pa.shape == pb.shape and int(np.abs(pa[40:] - pb[40:]).max(initial=0)) <= 8


def drawn(png: bytes) -> bool:
    """Some of the page below the top bar is in saturated colour (curves, bars, the arm; the viewer's own UI is grey)."""
    import io

    import numpy as np
    from PIL import Image

    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)[60:]
    return float(((rgb.max(axis=2) - rgb.min(axis=2)) > 60).mean()) > 0.002


def shoot(rrd: Path, out: Path, wait: float, chromium: str, profile: Path) -> None:
    web, grpc = free_port(), free_port()
    rerun_cli = Path(sys.executable).with_name("rerun")
    server = subprocess.Popen([str(rerun_cli), "--web-viewer", "--bind", "127.0.0.1", "--port", str(grpc), "--web-viewer-port", str(web), str(rrd)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=dict(os.environ, HOME=str(profile)), start_new_session=True)
    url = f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy&renderer=webgl"
    try:
        time.sleep(3)
        with Chromium(chromium, profile / f"chrome{web}") as browser:
            browser.open(url)
            time.sleep(wait)
            shot, deadline = browser.screenshot(), time.monotonic() + 4 * wait
            while time.monotonic() < deadline:  # settled: the same picture twice, 10 s apart (the stream has arrived)
                time.sleep(10)
                again = browser.screenshot()
                if same_picture(shot, again) and drawn(again):
                    break
                shot = again
            out.write_bytes(again)
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=20)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "img")
    parser.add_argument("--wait", type=float, default=60.0, help="seconds before the first look; then until two looks agree")
    parser.add_argument("--only", default="", help="comma-separated picture names")
    args = parser.parse_args()
    chromium = find_chromium()
    if chromium is None:
        sys.exit("chromium is not installed (apt-get install chromium)")
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name, layout in VIEWS.items():
            if args.only and name not in args.only.split(","):
                continue
            run_with_layout(tmp / name, layout)
            for attempt in range(3):  # a busy machine can leave the browser without a reply: start it again
                try:
                    shoot(tmp / name / "run.rrd", args.out / f"{name}.png", args.wait, chromium, tmp)
                    break
                except TimeoutError:
                    print(f"{name}: no reply from chromium (attempt {attempt + 1})", flush=True)
            print(f"wrote {args.out / f'{name}.png'}", flush=True)


if __name__ == "__main__":
    main()
