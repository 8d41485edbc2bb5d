"""CI never passes with the PostgreSQL tests skipped (issue 23, item 7): under ``CI=true``
``.ci/pg.sh`` fails in one line when it cannot provide PostgreSQL, ``.ci/run`` stops before
the suite, and the PostgreSQL tests fail rather than skip when their URL is missing.

PostgreSQL "unable to start" is simulated with ``GLASSRECON_PG_BINDIR``: a folder whose
``initdb`` and ``pg_ctl`` fail, so nothing is installed, started or left running."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def scratch() -> Iterator[Path]:
    """A folder the "postgres" user can reach (pg.sh runs initdb and pg_ctl as that user
    when root; pytest's own tmp_path sits under a 0700 folder)."""
    d = Path(tempfile.mkdtemp(prefix="glassrecon-ci-test-"))
    d.chmod(0o755)
    try:
        yield d
    finally:
        shutil.rmtree(d, ignore_errors=True)


def _env(scratch: Path, ci: str | None) -> dict[str, str]:
    """pg.sh's environment: initdb makes an empty cluster folder, pg_ctl never starts."""
    scratch.mkdir(parents=True, exist_ok=True)
    scratch.chmod(0o755)
    bindir = scratch / "pgbin"
    bindir.mkdir()
    (bindir / "initdb").write_text('#!/bin/sh\nwhile [ $# -gt 0 ]; do [ "$1" = -D ] && mkdir -p "$2" '
                                   '&& echo 15 > "$2/PG_VERSION"; shift; done\nexit 0\n')
    (bindir / "pg_ctl").write_text("#!/bin/sh\necho 'pg_ctl: could not start server' >&2\nexit 1\n")
    for f in bindir.iterdir():
        f.chmod(0o755)
    env = {k: v for k, v in os.environ.items() if k not in ("CI", "GLASSRECON_TEST_PG_URL")}
    env.update(GLASSRECON_PG_BINDIR=str(bindir), GLASSRECON_PG_DIR=str(scratch / "pg"),
               GLASSRECON_PG_PORT="1")
    if ci is not None:
        env["CI"] = ci
    return env


def _source_pg(scratch: Path, ci: str | None) -> subprocess.CompletedProcess[str]:
    script = ('set -euo pipefail; source .ci/pg.sh; '
              'echo "SOURCED url=${GLASSRECON_TEST_PG_URL:-unset}"')
    return subprocess.run(["bash", "-c", script], cwd=ROOT, env=_env(scratch, ci),
                          capture_output=True, text=True, timeout=60)


def test_pg_sh_skips_outside_ci_and_fails_in_one_line_under_ci(scratch: Path) -> None:
    if shutil.which("bash") is None:
        pytest.skip("bash is not installed")
    local = _source_pg(scratch / "a", None)
    assert local.returncode == 0, local.stderr
    assert "SOURCED url=unset" in local.stdout
    assert "PostgreSQL tests will be skipped" in local.stderr

    ci = _source_pg(scratch / "b", "true")
    assert ci.returncode != 0
    assert "SOURCED" not in ci.stdout
    ours = [line for line in ci.stderr.splitlines() if line.startswith("[pg.sh] error:")]
    assert len(ours) == 1 and ci.stderr.rstrip().splitlines()[-1] == ours[0]
    assert "PostgreSQL did not start" in ours[0] and "CI=true" in ours[0]
    assert "will be skipped" not in ci.stderr


def test_ci_run_stops_before_the_suite_under_ci(tmp_path: Path, scratch: Path) -> None:
    """``.ci/run`` as it is, in a copy whose scripts/test only says that it ran."""
    repo = tmp_path / "repo"
    shutil.copytree(ROOT / ".ci", repo / ".ci")
    (repo / "scripts").mkdir()
    (repo / "scripts" / "test").write_text("#!/bin/sh\necho SUITE-RAN\n")
    (repo / "scripts" / "test").chmod(0o755)
    runs = {}
    for ci in (None, "true"):
        runs[ci] = subprocess.run(["bash", str(repo / ".ci" / "run")], env=_env(scratch / str(ci), ci),
                                  capture_output=True, text=True, timeout=60)
    assert runs[None].returncode == 0 and "SUITE-RAN" in runs[None].stdout
    assert runs["true"].returncode != 0 and "SUITE-RAN" not in runs["true"].stdout
    assert "[pg.sh] error:" in runs["true"].stderr


@pytest.mark.slow
def test_postgresql_tests_fail_instead_of_skipping_under_ci(tmp_path: Path) -> None:
    test = "tests/app/test_storage.py::test_datetimes_come_back_timezone_aware_utc"
    env = {k: v for k, v in os.environ.items() if k != "GLASSRECON_TEST_PG_URL"}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    out = {}
    for ci in ("", "true"):
        env["CI"] = ci
        p = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rfs",
                            f"{test}[postgresql]"], cwd=ROOT, env=env, capture_output=True, text=True,
                           timeout=120)
        out[ci] = p
    assert out[""].returncode == 0 and "1 skipped" in out[""].stdout
    assert out["true"].returncode == 1 and "1 error" in out["true"].stdout  # the fixture fails it
    assert "GLASSRECON_TEST_PG_URL is not set and CI=true" in out["true"].stdout
