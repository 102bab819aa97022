"""``calsim view FILE.rrd``: open a recording in the Rerun viewer that ships with rerun-sdk.

Two ways to look at a recording:

- the native viewer (needs a display: ``DISPLAY`` or ``WAYLAND_DISPLAY`` on Linux);
- ``--web``: Rerun's web viewer served on 127.0.0.1 (an HTTP port for the page, a gRPC port for
  the data) for any browser, also on a headless machine through an SSH tunnel. The printed URL
  asks for the WebGL renderer: the default WebGPU renderer fails on machines without a GPU
  (software rendering), WebGL works everywhere.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Annotated
from urllib.parse import quote

import typer

from calsim.files.exceptions import InputError

from .app import app

RRD_MAGIC = b"RRF2"  # the first bytes of every .rrd file rerun-sdk 0.41 writes
HOST = "127.0.0.1"
DEFAULT_WEB_PORT = 9090
DEFAULT_GRPC_PORT = 9876


def viewer_binary() -> str:
    """The viewer binary installed beside this Python (the rerun-sdk wheel ships it)."""
    binary = Path(sys.executable).with_name("rerun")
    found = str(binary) if binary.exists() else shutil.which("rerun")
    if found is None:
        raise InputError("the rerun viewer is not installed (pip install rerun-sdk)")
    return found


def viewer_command(path: Path) -> list[str]:
    """Command line of the native viewer; its data port listens on 127.0.0.1 only."""
    return [viewer_binary(), "--bind", HOST, str(path)]


def web_command(path: Path, web_port: int, grpc_port: int) -> list[str]:
    """Command line that serves the web viewer and the recording on 127.0.0.1."""
    return [viewer_binary(), "--web-viewer", "--bind", HOST, "--port", str(grpc_port), "--web-viewer-port", str(web_port), str(path)]


def web_url(web_port: int, grpc_port: int) -> str:
    """The page to open: the viewer, told where the data is and to render with WebGL."""
    data = quote(f"rerun+http://{HOST}:{grpc_port}/proxy", safe="")
    return f"http://{HOST}:{web_port}/?url={data}&renderer=webgl"


def check_recording(path: Path) -> None:
    """Refuse anything that is not a readable Rerun recording before a viewer starts."""
    if not path.is_file():
        raise InputError(f"no such recording: {path}")
    try:
        with open(path, "rb") as f:
            head = f.read(len(RRD_MAGIC))
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}") from None
    if head != RRD_MAGIC:
        raise InputError(f"{path} is not a Rerun recording (.rrd): `calsim run`, `calibrate --rrd`, `compare --rrd` and `study` write them")


def has_display() -> bool:
    if sys.platform != "linux":
        return True  # macOS and Windows always have a window system
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def check_port_free(port: int, option: str) -> None:
    if not 0 < port < 65536:
        raise InputError(f"{option} must be a port number 1..65535, got {port}")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((HOST, port))
        except OSError:
            raise InputError(f"port {port} on {HOST} is in use; choose another with {option}") from None


@app.command()
def view(
    path: Annotated[Path, typer.Argument(help="Recording to open (.rrd).")],
    web: Annotated[bool, typer.Option("--web", help="Serve Rerun's web viewer on 127.0.0.1 instead (no display needed); open the printed URL.")] = False,
    web_port: Annotated[int, typer.Option(help="--web: HTTP port of the viewer page.")] = DEFAULT_WEB_PORT,
    grpc_port: Annotated[int, typer.Option(help="--web: port the page fetches the recording from.")] = DEFAULT_GRPC_PORT,
    print_only: Annotated[bool, typer.Option("--print-command", help="Print the viewer command instead of running it.")] = False,
) -> None:
    """Open a recording in the Rerun viewer (a window, or --web for a browser)."""
    check_recording(path)
    if not web:
        command = viewer_command(path)
        if print_only:
            typer.echo(" ".join(command))
            return
        if not has_display():
            raise InputError(f"no display here (DISPLAY is not set); serve the viewer to a browser instead: calsim view --web {path}")
        raise SystemExit(subprocess.call(command))
    if web_port == grpc_port:
        raise InputError("--web-port and --grpc-port must differ")
    command = web_command(path, web_port, grpc_port)
    if print_only:
        typer.echo(" ".join(command))
        typer.echo(web_url(web_port, grpc_port))
        return
    check_port_free(web_port, "--web-port")
    check_port_free(grpc_port, "--grpc-port")
    typer.echo(f"serving {path} on {HOST}; open {web_url(web_port, grpc_port)}  (Ctrl-C stops)")
    env = dict(os.environ, RUST_LOG=os.environ.get("RUST_LOG", "warn"))  # rerun's own log repeats a URL without the renderer flag
    raise SystemExit(serve(command, env))


STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)  # SIGINT arrives as KeyboardInterrupt
STOP_GRACE_S = 5.0  # the server's time to end after SIGTERM before it is killed


class _Stopped(Exception):
    def __init__(self, signum: int):
        self.signum = signum


def _raise_stopped(signum, frame):
    raise _Stopped(signum)


def _end_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    """Linux: the server gets SIGTERM when calsim dies, even by SIGKILL (prctl PR_SET_PDEATHSIG)."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)
    except (OSError, AttributeError):
        pass


def serve(command: list[str], env: dict) -> int:
    """Run the viewer server until it ends or calsim gets SIGINT, SIGTERM or SIGHUP; then end the
    server (SIGTERM, SIGKILL after STOP_GRACE_S) so its ports are free. Returns the exit code
    (128 + the signal when stopped)."""
    # its own process group: the `rerun` script beside Python starts the real binary as a child, and
    # both must end; Ctrl-C in the terminal reaches calsim, which ends the group
    child = subprocess.Popen(command, env=env, start_new_session=True, preexec_fn=_end_with_parent if sys.platform == "linux" else None)
    previous = {sig: signal.signal(sig, _raise_stopped) for sig in STOP_SIGNALS}
    try:
        return child.wait()
    except KeyboardInterrupt:
        return 128 + signal.SIGINT
    except _Stopped as stop:
        return 128 + stop.signum
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        _end_group(child)


def _end_group(child: subprocess.Popen) -> None:
    """SIGTERM to the server's process group, SIGKILL after STOP_GRACE_S if it is still there."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(child.pid, sig)
        except ProcessLookupError:
            break
        try:
            child.wait(STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            continue
        try:  # the leader ended: give the rest of the group (the real binary) the same grace
            for _ in range(int(STOP_GRACE_S / 0.05)):
                os.killpg(child.pid, 0)
                time.sleep(0.05)
        except ProcessLookupError:
            break
