"""Every output flag of every command writes a device, a FIFO or a descriptor path in place
and never replaces it (issue 23, item 6): ``eval --json/--csv``, ``align --out``,
``export-ply --out``, ``masks import-coco --report``, ``masks export-coco FILE``,
``plan --out/--compare``; ``export-bag`` refuses one. ``-`` is standard output.

The device cases run in a private mount namespace (``unshare``): a tmpfs over a scratch
folder, a null device made there (``mknod``, or ``/dev/null`` bind-mounted onto a file when
``mknod`` is not allowed) and a link to ``/proc/self/fd/1`` standing for ``/dev/stdout``.
Nothing here ever names the machine's own ``/dev``."""

from __future__ import annotations

import importlib.util
import json
import os
import select
import shutil
import stat
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import pytest

from app.cli import main
from glassrecon_core.io import dataset as ds
from glassrecon_core.io.special import is_special_file, own_descriptor

ROOT = Path(__file__).resolve().parents[2]
STEM = "synth_0000"


class _FifoReader:
    """Collect what is written to a FIFO (opened non-blocking, so a test never hangs when
    the code under test does not open it)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        self.data = bytearray()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            ready, _, _ = select.select([self.fd], [], [], 0.05)
            chunk = os.read(self.fd, 65536) if ready else b""
            self.data += chunk
            if not chunk and self._stop.is_set():
                return

    def close(self) -> bytes:
        self._stop.set()
        self._thread.join(10)
        os.close(self.fd)
        return bytes(self.data)


def _stdout_to(path: Path) -> int:
    """Point fd 1 at ``path`` (a regular file); returns the saved fd 1."""
    sys.stdout.flush()
    saved = os.dup(1)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(fd, 1)
    os.close(fd)
    return saved


def _stdout_back(saved: int) -> None:
    sys.stdout.flush()
    os.dup2(saved, 1)
    os.close(saved)


def _is_null(path: Path) -> bool:
    st = os.lstat(path)
    return stat.S_ISCHR(st.st_mode) and os.major(st.st_rdev) == 1 and os.minor(st.st_rdev) == 3


def _namespace_driver(scratch: str, dataset: str, work: str, parent_ns: str) -> None:
    """Runs inside ``unshare --mount``: every file output onto a null device and onto a
    link standing for /dev/stdout; writes what it saw to WORK/result.json."""
    if os.readlink("/proc/self/ns/mnt") == parent_ns:
        raise SystemExit("not in a private mount namespace: refusing to make devices")
    s, root, w = Path(scratch), Path(dataset), Path(work)
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=16m", "tmpfs", str(s)], check=True)
    nodes = ["null", "null.png", "null.npy", "null.bag"]
    for name in nodes:
        try:
            os.mknod(s / name, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
        except PermissionError:  # user namespace: bind the null device onto a plain file
            (s / name).touch()
            subprocess.run(["mount", "--bind", "/dev/null", str(s / name)], check=True)
    os.symlink("/proc/self/fd/1", s / "stdout")
    null = str(s / "null")
    res: dict[str, Any] = {}

    def run(key: str, argv: list[str]) -> None:
        res[key] = main(argv)

    run("eval", ["eval", str(root), "--prior", "synthetic-depth", "--json", null, "--csv", null])
    run("export-ply", ["export-ply", str(root), STEM, "--depth", "raw", "--out", null])
    run("align", ["align", "--raw", str(root / "sensor_depths" / f"{STEM}.png"),
                  "--prior", str(root / "priors" / "synthetic-depth" / f"{STEM}.npy"),
                  "--out", str(s / "null.npy")])
    run("align-png", ["align", "--raw", str(root / "sensor_depths" / f"{STEM}.png"),
                      "--prior", str(root / "priors" / "synthetic-depth" / f"{STEM}.npy"),
                      "--out", str(s / "null.png")])
    run("export-coco", ["masks", "export-coco", str(root), null])
    coco = w / "coco.json"
    run("export-coco-file", ["masks", "export-coco", str(root), str(coco)])
    run("import-coco", ["masks", "import-coco", str(root), str(coco), "--dry-run", "--report", null])
    run("export-bag", ["export-bag", str(root), str(s / "null.bag")])
    if importlib.util.find_spec("skimage") is not None:
        import numpy as np

        from glassrecon_core.nav.mapping import FREE, OccupancyGrid, write_occupancy_map

        _, yml = write_occupancy_map(OccupancyGrid(data=np.full((40, 40), FREE, np.int8), resolution_m=0.1),
                                     w / "map" / "map.yaml")
        run("plan", ["plan", str(yml), "--start", "1", "1", "--goal", "3", "3",
                     "--out", str(s / "null.png"), "--compare", null])
    else:
        res["plan"] = 0
    # /dev/stdout stand-in while fd 1 is a regular file: the report lands in that file
    saved = _stdout_to(w / "stdout.txt")
    try:
        run("eval-stdout", ["eval", str(root), "--prior", "synthetic-depth",
                            "--json", str(s / "stdout")])
    finally:
        _stdout_back(saved)
    res["nodes_intact"] = {n: _is_null(s / n) for n in nodes}
    res["stdout_link_intact"] = os.path.islink(s / "stdout")
    res["scratch_files"] = sorted(p.name for p in s.iterdir())
    (w / "result.json").write_text(json.dumps(res))


def _unshare() -> list[str]:
    if shutil.which("unshare") is None or shutil.which("mount") is None:
        pytest.skip("unshare or mount is not installed")
    base = ["unshare", "--mount", "--propagation", "private"]
    cmd = base if os.geteuid() == 0 else [*base, "--map-root-user"]
    probe = subprocess.run([*cmd, "true"], capture_output=True, timeout=30)
    if probe.returncode != 0:
        pytest.skip(f"no private mount namespace here: {probe.stderr.decode().strip()}")
    return cmd


@pytest.mark.slow
def test_every_output_flag_writes_a_device_in_place_in_a_private_namespace(
        dataset_dir: Path, tmp_path: Path) -> None:
    cmd = _unshare()
    scratch, work = tmp_path / "scratch", tmp_path / "work"
    scratch.mkdir()
    work.mkdir()
    code = ("import sys; from tests.app.test_special_outputs import _namespace_driver as d; "
            "d(*sys.argv[1:])")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
           "GLASSRECON_NO_PROGRESS": "1"}
    p = subprocess.run([*cmd, sys.executable, "-c", code, str(scratch), str(dataset_dir), str(work),
                        os.readlink("/proc/self/ns/mnt")],
                       capture_output=True, text=True, timeout=240, cwd=ROOT, env=env)
    assert p.returncode == 0, p.stderr[-3000:]
    res = json.loads((work / "result.json").read_text())
    assert res["nodes_intact"] == {"null": True, "null.png": True, "null.npy": True, "null.bag": True}
    assert res["stdout_link_intact"] is True
    # nothing written beside the devices (no temporary files, no PATH.json sidecars)
    assert res["scratch_files"] == ["null", "null.bag", "null.npy", "null.png", "stdout"]
    for key in ("eval", "export-ply", "align", "align-png", "export-coco", "import-coco", "plan",
                "eval-stdout"):
        assert res[key] == 0, (key, p.stderr[-3000:])
    assert res["export-bag"] == 2
    assert "is a device, FIFO or descriptor, not a file" in p.stderr
    report = json.loads((work / "stdout.txt").read_text())  # the report alone: the table went to stderr
    assert {"methods", "samples", "skipped", "requests"} <= set(report)
    assert "| robust |" in p.stderr
    assert Path("/dev/null").is_char_device()


def test_a_fifo_gets_the_output_and_stays_a_fifo(dataset_dir: Path, tmp_path: Path) -> None:
    """``>(...)`` process substitution: the reader gets the report; the FIFO is not replaced."""
    fifo = tmp_path / "report.fifo"
    os.mkfifo(fifo)
    reader = _FifoReader(fifo)
    try:
        rc = main(["eval", str(dataset_dir), "--prior", "synthetic-depth", "--csv", str(fifo)])
    finally:
        data = reader.close()
    assert rc == 0
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert data.decode().splitlines()[0].startswith("stem,")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dataset", "report.fifo"]

    os.unlink(fifo)
    os.mkfifo(fifo)
    reader = _FifoReader(fifo)
    try:
        rc = main(["export-ply", str(dataset_dir), STEM, "--depth", "raw", "--out", str(fifo)])
    finally:
        data = reader.close()
    assert rc == 0 and stat.S_ISFIFO(os.lstat(fifo).st_mode) and data.startswith(b"ply\n")


def test_dash_is_stdout_and_the_table_goes_to_stderr(
        dataset_dir: Path, tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    assert main(["eval", str(dataset_dir), "--prior", "synthetic-depth", "--json", "-"]) == 0
    cap = capfd.readouterr()
    assert {"methods", "samples", "skipped", "requests"} <= set(json.loads(cap.out))
    assert "| robust |" in cap.err
    assert not (Path.cwd() / "-").exists()


def test_a_descriptor_path_is_written_through_the_descriptor(tmp_path: Path) -> None:
    """``/proc/self/fd/N`` of a regular file: written at the descriptor's position (what the
    shell's ``> out.txt`` then ``--csv /dev/stdout`` needs), the file is not replaced."""
    target = tmp_path / "out.txt"
    fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        os.write(fd, b"table\n")
        inode = os.fstat(fd).st_ino
        path = f"/proc/self/fd/{fd}"
        assert is_special_file(path) and own_descriptor(path) == fd
        with ds.atomic_write(path, "w") as f:
            f.write("a,b\n")
        os.write(fd, b"after\n")
    finally:
        os.close(fd)
    assert target.read_text() == "table\na,b\nafter\n"
    assert os.stat(target).st_ino == inode


def test_a_failed_write_leaves_a_special_target_untouched(tmp_path: Path) -> None:
    fifo = tmp_path / "x.fifo"
    os.mkfifo(fifo)
    reader = _FifoReader(fifo)
    try:
        with pytest.raises(RuntimeError), ds.atomic_write(fifo, "w") as f:
            f.write("half")
            raise RuntimeError("boom")
    finally:
        data = reader.close()
    assert data == b"" and stat.S_ISFIFO(os.lstat(fifo).st_mode)


def test_regular_files_and_missing_paths_are_not_special(tmp_path: Path) -> None:
    f = tmp_path / "a.json"
    assert not is_special_file(f)
    f.write_text("{}")
    assert not is_special_file(f) and not is_special_file(tmp_path)
    link = tmp_path / "link.json"
    link.symlink_to(f)
    assert not is_special_file(link)
    for p in ("/dev/null", "/dev/stdout", "/dev/fd/1", "/proc/self/fd/2"):
        assert is_special_file(p)  # only asked, never written
    assert own_descriptor("/dev/stdout") == 1 and own_descriptor("/dev/stderr") == 2
    assert own_descriptor("/dev/null") is None
