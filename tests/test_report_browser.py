"""The report in a real browser: headless Chromium shows no console error and loads nothing.

Runs where Debian's `chromium` is installed (`apt-get install chromium`); elsewhere the static
checks of test_report.py (no external URL, every image a decodable PNG data URI) stand in.
"""

from __future__ import annotations

import shutil
import subprocess

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium is not installed")


def test_report_renders_without_console_errors(tmp_path):
    from armbench.report import make_report
    from armbench.sweep import sweep

    run = tmp_path / "run"
    sweep(methods="linear,dmp", shapes="Angle,Sine", scenarios="none,push", trials=3,
          sim="kinematic", out=run, workers=1, progress=False)
    html = make_report(run, tmp_path / "report.html")
    shot = tmp_path / "shot.png"
    proc = subprocess.run(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
         "--no-first-run", "--disable-background-networking", "--disable-component-update",
         "--disable-sync", f"--user-data-dir={tmp_path / 'profile'}", "--enable-logging=stderr",
         "--v=0", "--host-resolver-rules=MAP * ~NOTFOUND", "--window-size=1200,2000",
         f"--screenshot={shot}", html.as_uri()],
        capture_output=True, text=True, timeout=120)
    assert shot.exists() and shot.stat().st_size > 10_000
    console = [line for line in proc.stderr.splitlines() if "CONSOLE" in line
               or "Uncaught" in line or "ERR_" in line or "Failed to load" in line]
    assert console == []
