"""`btfrig serve`: the daemon: REST API for the lab PC, live web page for the technician."""

from __future__ import annotations

import argparse
import ipaddress
import signal
import sys
import threading
from pathlib import Path

from btfrig.errors import BtfrigError
from btfrig.rig import DEFAULT_RIG_PATH


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("serve", help="the daemon: REST API and the technician's web page",
                              description=__doc__)
    p.add_argument("--rig", type=Path, default=None, metavar="FILE", help=f"rig file (default: {DEFAULT_RIG_PATH})")
    p.add_argument("--device", default="sim", metavar="PORT|sim",
                   help="the board's serial port, or sim: a simulated rig with its synthetic camera (default)")
    p.add_argument("--firmware", type=Path, default=None, metavar="ELF",
                   help="with --device sim: run this firmware ELF in simavr instead of the Python twin")
    p.add_argument("--frames", type=Path, default=None, metavar="DIR",
                   help="with a real port: the folder where the tethered camera's files arrive")
    p.add_argument("--camera", default=None, metavar="gphoto2[:MODEL[@PORT]]",
                   help="take the frames from the camera through libgphoto2, checked before each session "
                        "(docs/camera.md); with --device sim, the simulated camera's card")
    p.add_argument("--data", type=Path, default=Path("btfrig-data"), metavar="DIR",
                   help="where datasets and plans live; nothing outside it is ever served (default: ./btfrig-data)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8000, help="TCP port (default 8000)")
    p.add_argument("--token-file", type=Path, default=None, metavar="FILE",
                   help="bearer token file (default: DATA/.token, created with mode 0600 on first start; "
                        "BTFRIG_TOKEN in the environment wins)")
    p.add_argument("--frame-timeout", type=float, default=None, metavar="S",
                   help="seconds a shot may wait for its frame before it is retaken")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import uvicorn

    from btfrig.daemon.app import create_app
    from btfrig.daemon.auth import load_or_create_token
    from btfrig.daemon.service import Daemon
    from btfrig.session import SessionOptions

    if not 0 < args.port < 65536:
        print(f"btfrig serve: error: --port must be 1..65535, got {args.port}", file=sys.stderr)
        return 1
    try:
        ipaddress.ip_address(args.host)
    except ValueError:
        if args.host != "localhost":
            print(f"btfrig serve: error: --host must be an IP address, got {args.host!r}", file=sys.stderr)
            return 1
    options = SessionOptions()
    if args.frame_timeout is not None:
        options.frame_timeout_s = args.frame_timeout
    try:
        daemon = Daemon(rig_path=args.rig, device=args.device, data_dir=args.data, firmware=args.firmware,
                        frames=args.frames, options=options, camera=args.camera)
        token_file = args.token_file or daemon.data_dir / ".token"
        token, created = load_or_create_token(token_file)
        daemon.open()
    except BtfrigError as exc:
        print(f"btfrig serve: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    if created:
        print(f"btfrig serve: new bearer token written to {token_file} (mode 0600)", flush=True)
    else:
        print(f"btfrig serve: bearer token from {'BTFRIG_TOKEN' if not token_file.exists() else token_file}",
              flush=True)
    for name in daemon.resumable():
        print(f"btfrig serve: unfinished session {name}: resume it with POST /api/sessions/{name}/resume "
              "or the page's Resume button", flush=True)
    url = f"http://{args.host if ':' not in args.host else '[' + args.host + ']'}:{args.port}/"
    print(f"btfrig serve: listening on {url} (the page: {url}#token=...)", flush=True)

    config = uvicorn.Config(create_app(daemon, token), host=args.host, port=args.port, log_level="warning",
                            lifespan="off")
    server = uvicorn.Server(config)
    # uvicorn runs in a thread of its own (it leaves signals alone there); the main thread
    # waits for SIGTERM or Ctrl-C, pauses a running session cleanly, then stops the server.
    thread = threading.Thread(target=server.run, name="uvicorn", daemon=True)
    stopping = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stopping.set())
    thread.start()
    while not stopping.wait(0.5):
        if not thread.is_alive():  # the server could not start (port in use...)
            daemon.close()
            print(f"btfrig serve: error: the server on {url} stopped", file=sys.stderr)
            return 1
    daemon.close()
    server.should_exit = True
    thread.join(timeout=30)
    print("btfrig serve: stopped", flush=True)
    return 0
