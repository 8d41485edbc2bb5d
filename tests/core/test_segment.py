"""glassrecon_core.masks.segment with tiny SAM-signature ONNX models (tests/sam_models.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from glassrecon_core.errors import MaskError, SegmentationError
from glassrecon_core.masks import segment as S
from tests import sam_models


@pytest.fixture(scope="module")
def models(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("sam")
    return {"enc": sam_models.encoder(d / "enc.onnx"), "dec": sam_models.decoder(d / "dec.onnx"),
            "dec4": sam_models.decoder(d / "dec4.onnx", multimask=True),
            "bad": sam_models.wrong_decoder(d / "bad.onnx")}


RGB = np.random.default_rng(0).integers(0, 255, (120, 160, 3), dtype=np.uint8)


def test_resize_and_coords_follow_resize_longest_side():
    assert S.resized_hw((120, 160)) == (768, 1024)
    assert S.resized_hw((1000, 333)) == (1024, 341)  # int(333 * 1.024 + 0.5)
    c = S.transform_coords([[160, 120], [0, 0]], (120, 160))
    assert np.allclose(c, [[1024, 768], [0, 0]])


def test_preprocess_normalises_and_pads():
    x = S.preprocess_image(np.full((120, 160, 3), 255, np.uint8))
    assert x.shape == (1, 3, 1024, 1024) and x.dtype == np.float32
    assert np.allclose(x[0, 0, :768], (255 - 123.675) / 58.395, atol=1e-4)
    assert np.allclose(x[0, 2, :768], (255 - 103.53) / 57.375, atol=1e-4)
    assert not x[0, :, 768:].any()  # padded with zeros at the bottom


def test_prompt_arrays_pad_point_or_box_corners():
    coords, labels = S.prompt_arrays([[10, 20]], [1], None, (120, 160))
    assert coords.shape == (1, 2, 2) and labels.tolist() == [[1, -1]]
    assert np.allclose(coords[0, 1], 0)
    coords, labels = S.prompt_arrays([[10, 20]], [0], [1, 2, 30, 40], (120, 160))
    assert labels.tolist() == [[0, 2, 3]]
    assert np.allclose(coords[0, 2], [30 * 6.4, 40 * 6.4])


@pytest.mark.parametrize(("args", "field"), [
    (([], [], None), "points"),
    (([[1, 2]], [], None), "labels"),
    (([[1, 2]], [2], None), "labels[0]"),
    (([[170, 2]], [1], None), "points[0]"),
    (([[1, float("nan")]], [1], None), "points[0]"),
    (([], [], [10, 10, 5, 20]), "box"),
    (([], [], [10, 10, 500, 20]), "box"),
])
def test_bad_prompts_name_the_field(args, field):
    with pytest.raises(MaskError) as exc:
        S.check_prompt(*args, (120, 160))
    assert exc.value.field == field


def test_segment_click_gives_a_disk_around_it(models, tmp_path):
    seg = S.SamSegmenter(models["enc"], models["dec"], cache_dir=tmp_path)
    p = seg.segment(RGB, points=[[40, 60]], labels=[1])
    assert p.mask.shape == (120, 160) and p.mask.dtype == bool
    assert p.score == pytest.approx(sam_models.IOU)
    vv, uu = np.nonzero(p.mask)
    radius = sam_models.RADIUS / 6.4
    assert abs(uu.mean() - 40) < 1 and abs(vv.mean() - 60) < 1
    assert p.mask.sum() == pytest.approx(np.pi * radius ** 2, rel=0.05)


def test_multimask_picks_the_best_iou(models):
    seg = S.SamSegmenter(models["enc"], models["dec4"])
    p = seg.segment(RGB, points=[[100, 30]], labels=[1], box=[80, 10, 120, 50])
    assert p.index == sam_models.BEST_INDEX and p.mask.any()


def test_embeddings_are_cached_in_memory_and_on_disk(models, tmp_path):
    seg = S.SamSegmenter(models["enc"], models["dec"], cache_dir=tmp_path)
    e = seg.embedding(RGB)
    assert e.shape == (1, 256, 64, 64)
    # channel 0 = mean of the normalised R over each 16x16 block of the 1024 input
    x = S.preprocess_image(RGB)
    assert np.allclose(e[0, 0, 3, 5], x[0, 0, 48:64, 80:96].mean(), atol=1e-4)
    seg.embedding(RGB)
    assert (seg.misses, seg.hits) == (1, 1)
    files = list(tmp_path.rglob("*.npy"))
    assert len(files) == 1 and files[0].parent.name == seg.cache_key
    again = S.SamSegmenter(models["enc"], models["dec"], cache_dir=tmp_path)
    again.embedding(RGB)
    assert (again.misses, again.hits) == (0, 1)
    files[0].write_bytes(b"broken")  # a corrupt cache file is a miss, recomputed
    third = S.SamSegmenter(models["enc"], models["dec"], cache_dir=tmp_path)
    assert np.allclose(third.embedding(RGB), e) and third.misses == 1


def test_wrong_models_are_refused(models, tmp_path):
    with pytest.raises(SegmentationError, match="point_coords"):
        S.SamSegmenter(models["enc"], models["bad"])
    with pytest.raises(SegmentationError, match="not found"):
        S.SamSegmenter(tmp_path / "none.onnx", models["dec"])
    corrupt = tmp_path / "corrupt.onnx"
    corrupt.write_bytes(b"not onnx")
    with pytest.raises(SegmentationError, match="not a loadable ONNX model"):
        S.SamSegmenter(corrupt, models["dec"])


def test_models_that_do_not_fit_are_refused_at_load(models, tmp_path):
    """An encoder for another input size, or a decoder input of another type or rank,
    loaded fine and failed at the first click (503 'inference failed' or 'does not fit')."""
    from onnx import TensorProto

    small = sam_models.encoder(tmp_path / "enc512.onnx", size=512)  # embeddings 32x32
    with pytest.raises(SegmentationError, match=r"do not fit together.*\(1, 256, 32, 32\).*"
                                                r"\(1, 256, 64, 64\)"):
        S.SamSegmenter(small, models["dec"])
    S.SamSegmenter(models["enc"], sam_models.signature_decoder(tmp_path / "ok.onnx"))
    for name, sig, what in [
        ("orig_im_size", (TensorProto.INT64, [2]), "'orig_im_size' must be float32"),
        ("point_labels", (TensorProto.INT32, [1, "n"]), "'point_labels' must be float32"),
        ("point_coords", (TensorProto.FLOAT, ["n", 2]), "'point_coords' must be float32 of rank 3"),
        ("orig_im_size", (TensorProto.FLOAT, [3]), "must hold \\(H, W\\)"),
    ]:
        dec = sam_models.signature_decoder(tmp_path / f"{name}.onnx", **{name: sig})
        with pytest.raises(SegmentationError, match=what):
            S.SamSegmenter(models["enc"], dec)


def test_a_very_thin_image_is_refused_before_the_models():
    """SAM resizes a 1x3000 image to 0x1024: cv2.resize raised a bare cv2.error (a 500)."""
    assert S.resized_hw((1, 3000)) == (0, 1024)
    with pytest.raises(MaskError, match="too thin") as exc:
        S.check_prompt([[1500, 0]], [1], None, (1, 3000))
    assert exc.value.field is None
    S.check_prompt([[1500, 1]], [1], None, (2, 3000))  # int(0.68 + 0.5) = 1 row: fine
