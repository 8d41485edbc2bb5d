"""Durability: the real server process, a burst of saves, SIGKILL mid-burst, restart.

Every save the server acknowledged (HTTP 200) must be in the database after the restart,
the dataset files must match the database again, and SQLite must pass its integrity check.
"""

from __future__ import annotations

import os
import re
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import pytest

from app.db import open_database
from app.services.users import add_user
from app.settings import default_db_url
from glassrecon_core.annotation import load_annotation

from .conftest import STEMS

pytestmark = pytest.mark.slow

_URL_RE = re.compile(r"at (http://127\.0\.0\.1:\d+/)")


class Server:
    def __init__(self, root: Path) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "app", "serve", str(root), "--port", "0",
             "--log-level", "warning"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True,
            env={**os.environ, "GLASSRECON_NO_PROGRESS": "1"},
        )
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()  # blocks until the server printed its URL
        m = _URL_RE.search(line)
        if m is None:
            self.proc.kill()
            _, err = self.proc.communicate(timeout=10)
            raise AssertionError(f"server did not start: {line!r} {err[-2000:]!r}")
        self.url = m.group(1)

    def wait_ready(self, headers: dict[str, str]) -> None:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            try:
                if httpx.get(self.url + "api/me", headers=headers, timeout=2).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.05)
        raise AssertionError("server not ready after 30 s")

    def kill(self) -> None:
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(timeout=10)

    def stop(self) -> None:
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=15)
        except subprocess.TimeoutExpired:  # pragma: no cover
            self.kill()


def _points(stem_index: int, k: int) -> list[dict[str, Any]]:
    """A distinct, valid annotation for save number k (points inside the 160x120 image)."""
    u = 10.0 + (k % 100) * 0.5
    return [{"mask_id": None, "points": [[u, 10.0 + stem_index], [u + 20, 15.0], [u + 5, 40.0]]}]


def test_acknowledged_saves_survive_sigkill(dataset_dir: Path) -> None:
    db = open_database(default_db_url(dataset_dir))
    _, token = add_user(db, "burst", "annotator")
    db.dispose()
    headers = {"Authorization": f"Bearer {token}"}

    server = Server(dataset_dir)
    acked: dict[str, list[tuple[int, list[dict[str, Any]]]]] = {s: [] for s in STEMS}
    n_acked = threading.Semaphore(0)
    stop = threading.Event()
    try:
        server.wait_ready(headers)

        def burst(i: int, stem: str) -> None:
            with httpx.Client(base_url=server.url, headers=headers, timeout=10) as c:
                version = c.get(f"api/samples/{stem}/annotation").json()["version"]
                k = 0
                while not stop.is_set():
                    body = {"version": version, "instances": _points(i, k), "submit": k % 2 == 0}
                    try:
                        r = c.put(f"api/samples/{stem}/annotation", json=body)
                    except httpx.HTTPError:
                        return  # the server is gone
                    assert r.status_code == 200, r.text
                    version = r.json()["version"]
                    acked[stem].append((version, body["instances"]))
                    n_acked.release()
                    k += 1

        threads = [threading.Thread(target=burst, args=(i, s), daemon=True)
                   for i, s in enumerate(STEMS)]
        for t in threads:
            t.start()
        for _ in range(24):  # SIGKILL once 24 saves were acknowledged, with more in flight
            assert n_acked.acquire(timeout=60), "saves stalled"
        server.kill()
        stop.set()
        for t in threads:
            t.join(15)
    finally:
        if server.proc.poll() is None:
            server.kill()
    assert sum(len(v) for v in acked.values()) >= 24

    server = Server(dataset_dir)
    try:
        server.wait_ready(headers)
        with httpx.Client(base_url=server.url, headers=headers, timeout=10) as c:
            for stem, saves in acked.items():
                if not saves:
                    continue
                current = c.get(f"api/samples/{stem}/annotation").json()
                last_version, last_points = saves[-1]
                # the newest acknowledged save, or one that committed without its answer
                assert current["version"] in (last_version, last_version + 1), stem
                if current["version"] == last_version:
                    assert [i["points"] for i in current["instances"]] == [
                        i["points"] for i in last_points]
                history = c.get(f"api/samples/{stem}/history", params={"limit": 500}).json()
                saved = {e["after"]["version"]: e["after"]["instances"] for e in history["items"]
                         if e["action"] == "annotation.save"}
                for version, points in saves:
                    assert version in saved, (stem, version)
                    assert [i["points"] for i in saved[version]] == [i["points"] for i in points]
                # the dataset file was brought back in step at startup
                on_disk = load_annotation(dataset_dir / "annotations" / f"{stem}.json")
                assert [i.points.tolist() for i in on_disk.instances] == [
                    i["points"] for i in current["instances"]]
    finally:
        server.stop()

    conn = sqlite3.connect(dataset_dir / ".glassrecon" / "annotations.db")
    try:
        assert conn.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
        assert conn.execute("PRAGMA foreign_key_check").fetchall() == []
    finally:
        conn.close()
