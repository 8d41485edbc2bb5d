"""Page actions shared by the browser tests (plain functions on a Playwright page; no
fixtures, no server): wait until ready, image pixel to client point, click a pixel, select
an instance, wait for the autosave, screenshots at several sizes."""

from __future__ import annotations

from pathlib import Path
from typing import Any

#: the browser tests' viewport (CSS px)
VIEWPORT = {"width": 1280, "height": 800}


def ready(page: Any) -> None:
    """Wait until the page says it is ready (``body[data-ready='true']``)."""
    page.wait_for_selector("body[data-ready='true']")


def client_point(page: Any, u: float, v: float) -> tuple[float, float]:
    """The client (CSS px) position of image pixel (u, v) in the annotate page's view."""
    pt = page.evaluate("([u, v]) => window.glassrecon.view.clientPoint(u, v)", [u, v])
    return pt["x"], pt["y"]


def click_pixel(page: Any, u: float, v: float, **kwargs: Any) -> None:
    """Click image pixel (u, v) of the annotate page's view (``kwargs``: Playwright's click
    options, e.g. ``button="right"``)."""
    page.mouse.click(*client_point(page, u, v), **kwargs)


def drag_pixels(page: Any, a: tuple[float, float], b: tuple[float, float], *, steps: int) -> None:
    """Press at image pixel ``a`` (u, v) of the annotate page's view, move to pixel ``b`` in
    ``steps`` mouse moves and release (both client points are read before the press)."""
    start, end = client_point(page, *a), client_point(page, *b)
    page.mouse.move(*start)
    page.mouse.down()
    page.mouse.move(*end, steps=steps)
    page.mouse.up()


def select(page: Any, mask_id: int) -> None:
    """Select instance ``mask_id`` with its key (1-9) on the annotate page."""
    key = page.evaluate("(k) => window.glassrecon.state.model.ids.indexOf(k) + 1", mask_id)
    page.keyboard.press(str(key))
    assert page.evaluate("() => window.glassrecon.state.selectedId") == mask_id


def wait_saved(page: Any) -> None:
    """Wait (up to 20 s) until the annotate page's autosave says saved."""
    page.wait_for_selector("#save-state[data-state='saved']", timeout=20_000)


def shots_at(page: Any, folder: Path, name: str, sizes: tuple[tuple[int, int], ...], *,
             full_page: bool = False) -> None:
    """Screenshots ``folder/name-<w>x<h>.png`` of the page at each (w, h) of ``sizes`` (CSS px),
    then back to :data:`VIEWPORT`."""
    for w, h in sizes:
        page.set_viewport_size({"width": w, "height": h})
        page.wait_for_timeout(300)  # canvases redraw on resize
        page.screenshot(path=str(folder / f"{name}-{w}x{h}.png"), full_page=full_page)
    page.set_viewport_size(VIEWPORT)
    page.wait_for_timeout(200)
