"""The pages' pure ES modules, run in Chromium: PNG decoding (16-bit depth, ids), instance
colours equal to the core's, the undo/redo model, snapping and ring selection, and the
sensor depth recovered in the browser against the dataset's own values."""

from __future__ import annotations

import base64
from typing import Any

import cv2
import numpy as np
import pytest

from tests.e2e.conftest import LiveServer, Session

pytestmark = pytest.mark.e2e


def _png_b64(image: np.ndarray) -> str:
    ok, buf = cv2.imencode(".png", image)
    assert ok
    return base64.b64encode(buf.tobytes()).decode()


DECODE = """async ([b64]) => {
  const { decodePng } = await import('/static/js/png.js');
  const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
  const png = await decodePng(bytes);
  return { width: png.width, height: png.height, channels: png.channels,
           bitDepth: png.bitDepth, data: Array.from(png.data) };
}"""


@pytest.fixture
def page(session: Any) -> Any:
    s: Session = session(None)
    s.page.goto("/login")
    yield s.page
    assert not s.js_errors()


def test_png_decoder_16_bit_grey_8_bit_grey_and_colour(page: Any) -> None:
    rng = np.random.default_rng(0)
    depth = rng.integers(0, 65535, size=(37, 53), dtype=np.uint16)
    depth[5:20, 10:30] = 12345  # flat parts make the encoder pick other row filters
    ids = (rng.integers(0, 4, size=(41, 29)) * (rng.random((41, 29)) > 0.5)).astype(np.uint8)
    bgr = rng.integers(0, 256, size=(23, 31, 3), dtype=np.uint8)
    cases: list[tuple[np.ndarray, int, int]] = [(depth, 1, 16), (ids, 1, 8), (bgr, 3, 8)]
    for image, channels, bits in cases:
        out = page.evaluate(DECODE, [_png_b64(image)])
        assert (out["height"], out["width"], out["channels"], out["bitDepth"]) == (
            image.shape[0], image.shape[1], channels, bits)
        expect = image if channels == 1 else image[..., ::-1]  # PNG stores RGB
        assert np.array_equal(np.array(out["data"]).reshape(expect.shape), expect)


def test_png_decoder_rejects_garbage(page: Any) -> None:
    msg = page.evaluate("""async () => {
      const { decodePng } = await import('/static/js/png.js');
      try { await decodePng(new Uint8Array([1, 2, 3, 4, 5, 6, 7, 8, 9])); return 'decoded'; }
      catch (e) { return e.message; }
    }""")
    assert msg == "not a PNG file"


def test_instance_colours_match_the_core(page: Any) -> None:
    from glassrecon_core.evaluation.colormap import instance_colors

    got = page.evaluate("""async () => {
      const { instanceColor } = await import('/static/js/colors.js');
      return Array.from({ length: 40 }, (_, i) => instanceColor(i + 1));
    }""")
    want = instance_colors(40)[1:].tolist()
    diff = np.abs(np.array(got) - np.array(want))
    assert diff.max() <= 1, (got[:5], want[:5])


def test_annotation_model_undo_redo_over_every_edit(page: Any) -> None:
    out = page.evaluate("""async () => {
      const { AnnotationModel } = await import('/static/js/editor.js');
      const m = new AnnotationModel([1, 2]);
      const log = [];
      const snap = () => log.push(JSON.stringify(m.toJSON()));
      m.addPoint(1, 10, 20); m.addPoint(1, 30, 40); m.addPoint(2, 5, 6); snap();
      m.movePoint(1, 0, 11, 21); snap();
      m.movePoint(1, 0, 12, 21, { coalesce: 'n' }); m.movePoint(1, 0, 13, 21, { coalesce: 'n' }); snap();
      m.removePoint(2, 0); snap();
      m.undo(); snap();            // the point of 2 is back
      m.undo(); snap();            // both nudges undone at once
      m.redo(); m.redo(); snap();  // back to the end
      m.undo(); m.addPoint(1, 1, 1); const canRedo = m.canRedo; snap();
      const near = m.nearest(12, 22, 2);
      return { log, canRedo, near, total: m.total(), rev: m.revision };
    }""")
    log = out["log"]
    assert log[0] == '[{"mask_id":1,"points":[[10,20],[30,40]]},{"mask_id":2,"points":[[5,6]]}]'
    assert '"points":[[13,21]' in log[2]
    assert '"mask_id":2' not in log[3]
    assert log[4] == log[2]
    assert log[5] == log[1]
    assert log[6] == log[3]
    assert out["canRedo"] is False  # a new edit clears the redo stack
    assert out["near"] == {"id": 1, "index": 0}
    assert out["total"] == 4


def test_snapping_and_ring_selection(page: Any) -> None:
    out = page.evaluate("""async () => {
      const { DepthField, snapPoint, instancesNear } = await import('/static/js/depth.js');
      const w = 40, h = 30;
      const ids = new Uint8Array(w * h), values = new Float32Array(w * h).fill(2.0);
      for (let v = 10; v < 20; v++) for (let u = 10; u < 20; u++) ids[v * w + u] = 1;  // glass 1
      for (let v = 10; v < 20; v++) for (let u = 30; u < 36; u++) ids[v * w + u] = 2;  // glass 2
      for (let v = 0; v < h; v++) values[v * w + 8] = 0;  // a column without readings
      const depth = new DepthField(w, h, values, { exact: true });
      const mask = { width: w, height: h, ids };
      return {
        kept: snapPoint(5, 5, depth, mask, 4),
        outOfGlass: snapPoint(11, 15, depth, mask, 4),
        offHole: snapPoint(8, 15, depth, mask, 4),
        none: snapPoint(15, 15, depth, mask, 4),
        near: instancesNear(24, 15, mask, 20).map((c) => c.id),
        onlyOne: instancesNear(5, 15, mask, 8).map((c) => c.id),
      };
    }""")
    assert out["kept"] == {"u": 5, "v": 5, "distance": 0}
    assert out["outOfGlass"]["u"] == 9 and out["outOfGlass"]["v"] == 15  # nearest non-glass
    assert out["offHole"]["distance"] == 1 and out["offHole"]["u"] in (7, 9)
    assert out["none"] is None  # deep inside the glass: never snapped into it
    assert out["near"] == [1, 2]  # nearest first (5 px vs 6 px)
    assert out["onlyOne"] == [1]


def test_sensor_depth_in_the_browser_matches_the_dataset(session: Any, live_server: LiveServer
                                                         ) -> None:
    from glassrecon_core.io.dataset import load_sample

    s: Session = session("ann")
    s.page.goto("/login")
    out = s.page.evaluate("""async () => {
      const { api } = await import('/static/js/api.js');
      const { loadSensorDepth, loadMaskIds } = await import('/static/js/depth.js');
      const detail = await api('/api/samples/synth_0001');
      const d = await loadSensorDepth(detail);
      const m = await loadMaskIds(detail);
      return { exact: d.exact, step: d.step, lo: d.lo, hi: d.hi, values: Array.from(d.values),
               ids: Array.from(m.ids) };
    }""")
    sample = load_sample(live_server.dataset, "synth_0001")
    got = np.array(out["values"], dtype=np.float32).reshape(sample.depth_m.shape)
    assert np.array_equal(np.array(out["ids"]).reshape(sample.mask.shape), sample.mask)
    valid = sample.depth_m > 0
    assert np.array_equal(got > 0, valid)
    # the server serves the sensor depth itself (sensor_depth.png, millimetres): exact
    assert out["exact"] is True
    err = np.abs(got[valid] - sample.depth_m[valid])
    assert err.max() <= 0.0005 + 1e-6, err.max()
    assert not s.js_errors()


def test_depth_recovered_from_the_colour_image_is_within_its_step(session: Any, live_server: LiveServer
                                                                   ) -> None:
    """The fallback when no exact sensor depth is served: invert the TURBO colours."""
    from glassrecon_core.io.dataset import load_sample

    s: Session = session("ann")
    s.page.goto("/login")
    out = s.page.evaluate("""async () => {
      const { depthFromColours } = await import('/static/js/depth.js');
      const d = await depthFromColours('/api/samples/synth_0001/depth/raw.png');
      return { exact: d.exact, step: d.step, lo: d.lo, hi: d.hi, values: Array.from(d.values) };
    }""")
    sample = load_sample(live_server.dataset, "synth_0001")
    got = np.array(out["values"], dtype=np.float32).reshape(sample.depth_m.shape)
    valid = sample.depth_m > 0
    assert out["exact"] is False and np.array_equal(got > 0, valid)
    inside = valid & (sample.depth_m > out["lo"]) & (sample.depth_m < out["hi"])
    assert inside.sum() > 0.5 * valid.sum()
    err = np.abs(got[inside] - sample.depth_m[inside])
    assert err.max() <= out["step"] * 0.5 + 1e-4, (err.max(), out["step"])
    assert not s.js_errors()
