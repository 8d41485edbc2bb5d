"""The demo's restart summary counts a sample that is in progress (autosaved, never
submitted) as work left to annotate (issue 26 item 9)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests.optional import import_or_skip


def _demo(data: Path, capsys: pytest.CaptureFixture[str]) -> str:
    from app.cli import main

    assert main(["demo", str(data), "--count", "3", "--no-nav", "--no-serve"]) == 0
    return capsys.readouterr().out


def test_the_restart_summary_counts_an_in_progress_sample_as_left_to_annotate(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import_or_skip("sqlalchemy")
    import sqlalchemy as sa

    from app.main import create_app
    from app.models import Sample
    from app.settings import Settings

    data = tmp_path / "demo"
    first = _demo(data, capsys)
    assert re.search(r"^  dataset: +3 samples: 2 annotated, 2 with ground truth, 1 left to annotate$",
                     first, re.M), first
    # the app indexed the samples; the annotator autosaved one annotated sample (in progress)
    app = create_app(Settings(dataset=data, index_masks_at_startup=False))
    db = app.state.services.db
    try:
        app.state.services.index.refresh()
        with db.write() as s:
            stem = s.execute(sa.select(Sample.stem).where(Sample.status == "labeled")
                             .order_by(Sample.stem)).scalars().first()
            assert stem is not None
            s.execute(sa.update(Sample).where(Sample.stem == stem).values(status="in_progress"))
    finally:
        db.dispose()
    again = _demo(data, capsys)
    assert re.search(r"^  dataset: +3 samples: 1 annotated, 2 with ground truth, 1 in progress, "
                     r"2 left to annotate$", again, re.M), again
