"""How long a new user waits after the install: ``make demo`` until the demo study is open.

Runs the README's own command (``make demo``, the install already done, as the issue counts
"within 60 s of the install finishing") with a fresh ``KINOPSIS_VAR_DIR`` (an empty SQLite
database and media folder, the embedded default: no ``DATABASE_URL``, no broker), time-stamps
each step as ``make`` echoes it, and polls the participant page ``/s/demo/`` until it answers
(the server is up) and until it answers 200 with the consent form (the study is live: its
clips are rendered). Then it stops the server and the background build.

    .venv/bin/python bench/bench_demo_start.py [--runs default,serial] [--timeout 600]

Each run names the background render's worker processes (``KINOPSIS_LOCAL_RENDER_WORKERS``):
``default`` leaves the Makefile's choice, ``serial`` renders in one process (the baseline).
Exits 0 and prints the figures; the target (live within 60 s) is printed, not asserted.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STEPS = ("manage.py migrate", "manage.py collectstatic", "manage.py seed_demo", "manage.py runserver")
RUNS = {"default": {}, "serial": {"KINOPSIS_LOCAL_RENDER_WORKERS": "1"}}


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _status(url: str) -> tuple[int, str]:
    try:
        with urllib.request.urlopen(url, timeout=5) as answer:  # noqa: S310 (our own server)
            return answer.status, answer.read().decode("utf-8", "replace")
    except urllib.error.HTTPError as exc:
        return exc.code, ""
    except (urllib.error.URLError, ConnectionError, TimeoutError, OSError):
        return 0, ""


def run_once(name: str, extra_env: dict[str, str], timeout: float) -> dict[str, float | None]:
    """One ``make demo`` from an empty var folder; seconds from its start to each event."""
    port = _free_port()
    var = tempfile.mkdtemp(prefix=f"kinopsis-demo-{name}-")
    env = {k: v for k, v in os.environ.items() if k not in ("DATABASE_URL", "CELERY_BROKER_URL")}
    env.update(KINOPSIS_VAR_DIR=var, KINOPSIS_ADMIN_PASSWORD="bench-demo-start", **extra_env)
    events: dict[str, float | None] = dict.fromkeys((*STEPS, "serving", "live"))
    start = time.monotonic()
    make = subprocess.Popen(
        ["make", "--no-print-directory", "demo", f"PORT={port}"],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,  # the background build too, so one killpg ends all
    )
    log: list[str] = []

    def read() -> None:
        for line in make.stdout:
            log.append(line)
            for step in STEPS:
                if step in line and events[step] is None:
                    events[step] = time.monotonic() - start

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    url = f"http://127.0.0.1:{port}/s/demo/"
    try:
        while time.monotonic() - start < timeout and make.poll() is None:
            code, body = _status(url)
            now = time.monotonic() - start
            if code and events["serving"] is None:
                events["serving"] = now
            if code == 200 and "<form" in body:  # a study not yet open answers 409
                events["live"] = now
                break
            time.sleep(0.25)
    finally:
        os.killpg(make.pid, signal.SIGTERM)
        try:
            make.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(make.pid, signal.SIGKILL)
    if events["live"] is None:
        sys.stdout.write("".join(log[-30:]))
    return events


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", default="default,serial", help=f"comma-separated, of {sorted(RUNS)}")
    parser.add_argument("--timeout", type=float, default=600.0)
    args = parser.parse_args()
    load = os.getloadavg()[0]
    print(f"make demo, install done, fresh var folder; load average {load:.1f} at start")
    header = ["run", *(s.split()[-1] for s in STEPS), "serving", "live"]
    rows = []
    for name in args.runs.split(","):
        events = run_once(name, RUNS[name], args.timeout)
        rows.append([name, *(f"{v:.1f}" if v is not None else "-" for v in events.values())])
        print(f"  {name}: live after {events['live'] or float('nan'):.1f} s (target <= 60 s)", flush=True)
    print("seconds from `make demo` to each step's start, the first answer and the open study:")
    print("  " + "  ".join(f"{h:>14}" for h in header))
    for row in rows:
        print("  " + "  ".join(f"{c:>14}" for c in row))
    print(f"load average at end {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
