"""The annotate page's residual legend (``p.residual-legend`` under a pane's residual table)
fits its pane card and the sidebar at 1280x800 and 1920x1080: no text runs out of the
sidebar (it did at 1280 px, a one-line ``white-space: nowrap`` legend), and the full rule
stays in the tooltips.

Runs on the shared :func:`tests.e2e.conftest.live_server` (read only: it opens a labeled
sample and saves nothing).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

from tests.e2e.conftest import Session

pytestmark = pytest.mark.e2e

SIZES = ((1280, 800), (1920, 1080))
#: A sample the live server's dataset ships labeled (with points, so with a residual table).
STEM = "synth_0001"

_BOXES = """() => [...document.querySelectorAll('p.residual-legend')].map((el) => {
  const box = (e) => { const r = e.getBoundingClientRect(); return {left: r.left, right: r.right}; };
  const card = el.closest('li.instance'), side = el.closest('.sidebar');
  const ink = document.createRange();  // the text itself, wherever it runs
  ink.selectNodeContents(el);
  return {scroll: el.scrollWidth, client: el.clientWidth, legend: box(el), ink: box(ink),
          card: box(card), side: box(side), text: el.innerText,
          tips: [el.title, ...[...el.querySelectorAll('[title]')].map((k) => k.title)]};
})"""


def test_the_residual_legend_fits_its_card_at_both_sizes(session: Callable[[str | None], Session]) -> None:
    s = session("ann")
    page: Any = s.page
    page.goto(f"/annotate?stem={STEM}")
    page.wait_for_selector("body[data-ready='true']")
    page.wait_for_selector("p.residual-legend")
    for w, h in SIZES:
        page.set_viewport_size({"width": w, "height": h})
        page.wait_for_timeout(250)
        legends = page.evaluate(_BOXES)
        assert legends, f"no residual legend at {w}x{h}"
        for lg in legends:
            where = f"at {w}x{h}: {lg}"
            assert lg["scroll"] <= lg["client"], f"the legend's text overflows its box {where}"
            card, side = lg["card"]["right"] + 0.5, lg["side"]["right"] + 0.5
            assert lg["legend"]["right"] <= card, f"the legend runs out of its card {where}"
            assert lg["legend"]["right"] <= side, f"the legend runs out of the sidebar {where}"
            assert lg["ink"]["right"] <= card, f"the legend's text runs out of its card {where}"
            assert lg["legend"]["left"] >= lg["card"]["left"] - 0.5, where
            for word in ("fine", "off the plane"):
                assert word in lg["text"], where
            # the exact rule is one hover away: the limit 3 sigma(z) + 3 mm and its values
            assert any("3 sigma(z) + 3 mm" in t for t in lg["tips"]), where
    assert not s.js_errors()
