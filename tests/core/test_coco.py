"""glassrecon_core.masks.coco: COCO instance segmentation in and out (pycocotools)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("pycocotools")

from pycocotools.coco import COCO  # noqa: E402

from glassrecon_core.errors import GlassReconError  # noqa: E402
from glassrecon_core.io import dataset
from glassrecon_core.masks import coco  # noqa: E402
from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset  # noqa: E402

W, H = 96, 72
# pycocotools itself (COCO.annToMask) warns about numpy 2's copy keyword
pytestmark = pytest.mark.filterwarnings("ignore:__array__ implementation:DeprecationWarning")


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("coco") / "src"
    write_synthetic_dataset(root, count=3, seed=3, config=SceneConfig(width=W, height=H))
    # give sample 1 a hole (RLE) and non-contiguous ids (3 and 7)
    p = dataset.sample_paths(root, "synth_0001").mask
    m = np.zeros((H, W), np.uint8)
    m[10:40, 10:50] = 3
    m[20:30, 20:30] = 0
    cv2.circle(m, (75, 50), 9, 7, -1)
    cv2.imwrite(str(p), m)
    return root


def _empty_copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("masks", "annotations"))
    return dst


def test_export_is_valid_coco_and_round_trips(source: Path, tmp_path: Path):
    data = coco.export_coco(source)
    path = tmp_path / "glass.json"
    path.write_text(json.dumps(data))
    api = COCO(str(path))  # pycocotools reads it
    assert len(api.getImgIds()) == 3
    for ann in api.loadAnns(api.getAnnIds()):  # each annotation decodes to its instance
        img = api.loadImgs(ann["image_id"])[0]
        stem = Path(img["file_name"]).stem
        ids = dataset.read_mask(dataset.sample_paths(source, stem).mask)
        assert np.array_equal(api.annToMask(ann).astype(bool), ids == ann["attributes"]["glassrecon_id"])
        assert ann["area"] == int((ids == ann["attributes"]["glassrecon_id"]).sum())
    kinds = {type(a["segmentation"]).__name__ for a in data["annotations"]}
    assert kinds == {"list", "dict"}  # polygons, and RLE for the pane with a hole

    dst = _empty_copy(source, tmp_path / "dst")
    report = coco.import_coco(dst, coco.read_coco(path))
    assert sorted(report.written) == ["synth_0000", "synth_0001", "synth_0002"]
    assert not report.problems
    for stem in report.written:
        a = cv2.imread(str(dataset.sample_paths(source, stem).mask), cv2.IMREAD_UNCHANGED)
        b = cv2.imread(str(dataset.sample_paths(dst, stem).mask), cv2.IMREAD_UNCHANGED)
        assert np.array_equal(a, b), stem


def test_rle_and_polygon_modes(source: Path):
    rle = coco.export_coco(source, mode="rle")
    assert all(isinstance(a["segmentation"], dict) for a in rle["annotations"])
    poly = coco.export_coco(source, mode="polygon")
    assert all(isinstance(a["segmentation"], list) for a in poly["annotations"])
    with pytest.raises(GlassReconError, match="mode"):
        coco.export_coco(source, mode="mesh")  # type: ignore[arg-type]


def test_import_reports_per_entry_and_keeps_existing(source: Path, tmp_path: Path):
    dst = _empty_copy(source, tmp_path / "dst")
    (dst / "masks").mkdir()
    existing = np.zeros((H, W), np.uint8)
    existing[1:3, 1:3] = 1
    cv2.imwrite(str(dst / "masks" / "synth_0002.png"), existing)
    data = {
        "images": [
            {"id": 1, "file_name": "some/dir/synth_0000.png", "width": W, "height": H},
            {"id": 2, "file_name": "unknown.jpg", "width": W, "height": H},
            {"id": 3, "file_name": "synth_0002.png", "width": W, "height": H},
            {"id": 4, "file_name": "synth_0001.png", "width": W + 1, "height": H},
        ],
        "categories": [{"id": 1, "name": "glass"}, {"id": 2, "name": "frame"}],
        "annotations": [
            # CVAT-style polygon in COCO pixel-corner coordinates: pixels 10..19 x 5..9
            {"id": 10, "image_id": 1, "category_id": 1, "segmentation": [[10, 5, 20, 5, 20, 10, 10, 10]]},
            {"id": 11, "image_id": 1, "category_id": 2, "segmentation": [[0, 0, 5, 0, 5, 5]]},
            {"id": 12, "image_id": 1, "category_id": 1, "segmentation": [[1, 2, 3]]},
            {"id": 13, "image_id": 1, "category_id": 1,
             "segmentation": {"counts": [5, 3], "size": [H, W]}},
            {"id": 14, "image_id": 1, "category_id": 1,
             "segmentation": coco.encode_instance(np.pad(np.ones((4, 4), bool), ((40, H - 44), (50, W - 54))),
                                                  mode="rle")[0]},
            {"id": 15, "image_id": 3, "category_id": 1, "segmentation": [[0, 0, 9, 0, 9, 9]]},
            {"id": 16, "image_id": 99, "category_id": 1, "segmentation": [[0, 0, 9, 0, 9, 9]]},
        ],
    }
    report = coco.import_coco(dst, data)
    assert report.written == ("synth_0000",)
    by_ref = {(e.what, e.ref): e for e in report.entries}
    assert by_ref[("annotation", "11")].status == "skipped"
    assert by_ref[("annotation", "12")].status == "error"
    assert "malformed" in by_ref[("annotation", "13")].message
    assert by_ref[("image", "unknown.jpg")].status == "skipped"
    assert "exists" in by_ref[("image", "synth_0002.png")].message
    assert "size" in by_ref[("image", "synth_0001.png")].message
    assert by_ref[("annotation", "16")].status == "error"
    m = cv2.imread(str(dst / "masks" / "synth_0000.png"), cv2.IMREAD_UNCHANGED)
    assert m[5:10, 10:20].tolist() == np.ones((5, 10), int).tolist()
    assert int((m == 1).sum()) == 50 and int((m == 2).sum()) == 16
    assert np.array_equal(cv2.imread(str(dst / "masks" / "synth_0002.png"), cv2.IMREAD_UNCHANGED), existing)
    again = coco.import_coco(dst, data, overwrite=True)
    assert "synth_0002" in again.written
    with pytest.raises(GlassReconError, match="no category named 'window'"):
        coco.import_coco(dst, data, category="window")
