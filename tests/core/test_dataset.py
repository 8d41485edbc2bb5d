from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from glassrecon_core.annotation import (
    Annotation,
    InstanceAnnotation,
    annotation_from_json,
    annotation_to_json,
)
from glassrecon_core.camera import Intrinsics
from glassrecon_core.errors import DatasetError
from glassrecon_core.io import dataset as ds
from tests.scenes import write_foreign_dataset


def _sample(stem: str = "s1", h: int = 12, w: int = 16) -> ds.Sample:
    rng = np.random.default_rng(0)
    mask = np.zeros((h, w), np.int32)
    mask[2:5, 3:7] = 1
    mask[7:10, 9:14] = 2
    return ds.Sample(
        stem=stem,
        rgb=rng.integers(0, 255, (h, w, 3), dtype=np.uint8),
        depth_m=rng.uniform(0.5, 5, (h, w)).astype(np.float32),
        mask=mask,
        intrinsics=Intrinsics(20.0, 20.0, 7.5, 5.5, w, h),
        depth_scale=1000.0,
        annotation=Annotation((InstanceAnnotation(1, np.array([[1.0, 1], [8, 1], [8, 6]])),)),
        gt_depth_m=rng.uniform(0.5, 5, (h, w)).astype(np.float32),
    )


def test_round_trip(tmp_path: Path) -> None:
    s = _sample()
    ds.write_sample(tmp_path, s)
    got = ds.load_sample(tmp_path, "s1")
    np.testing.assert_array_equal(got.rgb, s.rgb)
    np.testing.assert_allclose(got.depth_m, s.depth_m, atol=0.5 / 1000)
    np.testing.assert_array_equal(got.mask, s.mask)
    assert got.intrinsics == Intrinsics(20.0, 20.0, 7.5, 5.5, 16, 12, depth_scale=1000.0)
    assert got.depth_scale == 1000.0
    assert got.annotation is not None and got.annotation.instances[0].mask_id == 1
    np.testing.assert_array_equal(got.gt_depth_m, s.gt_depth_m)
    assert ds.list_stems(tmp_path) == ["s1"]


def test_reads_a_dataset_written_by_another_tool(tmp_path: Path) -> None:
    scenes = write_foreign_dataset(tmp_path)
    assert ds.list_stems(tmp_path) == ["room_a", "room_b"]
    s = ds.load_sample(tmp_path, "room_a")
    assert s.rgb.shape == (240, 320, 3) and s.depth_scale == ds.DEFAULT_DEPTH_SCALE
    assert s.instance_ids == [1, 2]  # binary 255 mask split into two panes
    sc = scenes["room_a"]
    np.testing.assert_allclose(s.depth_m, np.round(np.clip(sc.sensor_m, 0, 16) * 4000) / 4000, atol=1e-6)


def test_depth_scale_override_and_default(tmp_path: Path) -> None:
    ds.write_sample(tmp_path, _sample())
    a = ds.load_sample(tmp_path, "s1")
    b = ds.load_sample(tmp_path, "s1", depth_scale=2000.0)
    np.testing.assert_allclose(b.depth_m * 2, a.depth_m, rtol=1e-6)


def _break(tmp_path: Path, what: str) -> None:
    ds.write_sample(tmp_path, _sample())
    p = ds.sample_paths(tmp_path, "s1")
    if what == "missing depth":
        p.sensor_depth.unlink()
    elif what == "missing intrinsics":
        p.intrinsics.unlink()
    elif what == "unreadable rgb":
        p.rgb.write_bytes(b"not a png")
    elif what == "size mismatch":
        cv2.imwrite(str(p.mask), np.zeros((5, 5), np.uint8))
    elif what == "depth size mismatch":
        cv2.imwrite(str(p.sensor_depth), np.zeros((12, 15), np.uint16))
    elif what == "nan gt":
        g = np.ones((12, 16), np.float32)
        g[0, 0] = np.nan
        np.save(p.gt, g)
    elif what == "bad annotation":
        p.annotation.write_text(json.dumps({"instances": [{"mask_id": 1, "points": [[1, "x"]]}]}))
    elif what == "intrinsics size":
        p.intrinsics.write_text(json.dumps({"fx": 1, "fy": 1, "cx": 0, "cy": 0, "width": 99, "height": 12}))
    elif what == "missing mask":
        p.mask.unlink()


@pytest.mark.parametrize(
    ("what", "match"),
    [
        ("missing depth", r"sensor_depths/s1\.png: sensor depth not found"),
        ("missing intrinsics", r"intrinsics/s1\.json: intrinsics not found"),
        ("unreadable rgb", r"images/s1\.png: unreadable RGB image"),
        ("size mismatch", r"masks/s1\.png: glass mask is 5x5 but the RGB image is 16x12"),
        ("depth size mismatch", r"sensor_depths/s1\.png: sensor depth is 15x12"),
        ("nan gt", r"depths_npy/s1\.npy: contains NaN \(1 pixels\)"),
        ("bad annotation", r"annotations/s1\.json: instances\[0\]\.points\[0\] must be"),
        ("intrinsics size", r"intrinsics/s1\.json: intrinsics are for 99x12"),
        ("missing mask", r"masks/s1\.png: glass mask not found"),
    ],
)
def test_errors_name_the_file(tmp_path: Path, what: str, match: str) -> None:
    _break(tmp_path, what)
    with pytest.raises(DatasetError, match=match):
        ds.load_sample(tmp_path, "s1")


def test_optional_mask(tmp_path: Path) -> None:
    _break(tmp_path, "missing mask")
    s = ds.load_sample(tmp_path, "s1", require_mask=False)
    assert s.mask.max() == 0


@pytest.mark.parametrize("stem", ["../etc", "a/b", "/abs", "", "..", ".hidden", "a..b"])
def test_unsafe_stems_are_refused(stem: str) -> None:
    with pytest.raises(DatasetError, match="invalid sample name"):
        ds.sample_paths("/tmp", stem)


def test_missing_images_folder(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="images: not found"):
        ds.list_stems(tmp_path)


def test_depth_png_units_and_out_of_range(tmp_path: Path) -> None:
    d = np.array([[1.0, 0.0, np.nan, 20.0]], np.float32)
    ds.write_depth_png(tmp_path / "d.png", d, 4000)
    raw = cv2.imread(str(tmp_path / "d.png"), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16 and raw.tolist() == [[4000, 0, 0, 0]]  # 20 m > uint16 range
    np.testing.assert_allclose(ds.read_depth_png(tmp_path / "d.png", 4000), [[1.0, 0, 0, 0]])


def test_atomic_write_leaves_nothing_on_error(tmp_path: Path) -> None:
    target = tmp_path / "x.npy"
    ds.write_npy(target, np.ones(3))
    with pytest.raises(RuntimeError), ds.atomic_write(target) as f:
        f.write(b"partial")
        raise RuntimeError("crash")
    np.testing.assert_array_equal(np.load(target), np.ones(3))
    assert [p.name for p in tmp_path.iterdir()] == ["x.npy"]


def test_priors_storage(tmp_path: Path) -> None:
    ds.write_prior_info(tmp_path, ds.PriorInfo("da3", "depth", "DA3-L", metric=False))
    ds.write_prior(tmp_path, "da3", "s1", np.ones((4, 5)))
    assert ds.list_priors(tmp_path) == ["da3"]
    info = ds.read_prior_info(tmp_path, "da3")
    assert (info.space, info.model, info.metric) == ("depth", "DA3-L", False)
    assert ds.read_prior(tmp_path, "da3", "s1", shape=(4, 5)).dtype == np.float32
    with pytest.raises(DatasetError, match="prior is 5x4 but the sample is 4x4"):
        ds.read_prior(tmp_path, "da3", "s1", shape=(4, 4))
    with pytest.raises(DatasetError, match="no values for sample 's2'"):
        ds.read_prior(tmp_path, "da3", "s2")
    (tmp_path / "priors" / "da3" / "prior.json").write_text('{"space": "inverse"}')
    with pytest.raises(DatasetError, match="'space' must be"):
        ds.read_prior_info(tmp_path, "da3")
    with pytest.raises(DatasetError, match="invalid prior name"):
        ds.read_prior_info(tmp_path, "../x")


def test_annotation_json_round_trip_keeps_extra_keys() -> None:
    data = {"instances": [{"mask_id": 2, "points": [[1, 2], [3.5, 4]], "label": "door"}], "author": "ann"}
    a = annotation_from_json(data)
    assert annotation_to_json(a) == {
        "author": "ann",
        "instances": [{"label": "door", "mask_id": 2, "points": [[1, 2], [3.5, 4]]}],
    }


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ([], "expected a JSON object"),
        ({"instances": 3}, "'instances' must be a list"),
        ({"instances": [{"mask_id": -1, "points": []}]}, r"instances\[0\]\.mask_id"),
        ({"instances": [{"mask_id": 1, "points": [[1, float("nan")]]}]}, r"points\[0\] must be"),
        ({"instances": [{"mask_id": 1, "points": [[1, 2, 3]]}]}, r"points\[0\] must be"),
    ],
)
def test_bad_annotation_json(data: object, match: str) -> None:
    with pytest.raises(DatasetError, match=match):
        annotation_from_json(data)


def test_upper_case_image_suffix_is_found(tmp_path: Path) -> None:
    ds.write_sample(tmp_path, _sample(), rgb_ext=".jpg")
    (tmp_path / "images" / "s1.jpg").rename(tmp_path / "images" / "s1.JPG")
    assert ds.list_stems(tmp_path) == ["s1"]
    assert ds.sample_paths(tmp_path, "s1").rgb.name == "s1.JPG"
    assert ds.load_sample(tmp_path, "s1").rgb.shape == (12, 16, 3)


def test_empty_or_truncated_npy_names_the_file(tmp_path: Path) -> None:
    (tmp_path / "gt.npy").write_bytes(b"")
    with pytest.raises(DatasetError, match=r"gt\.npy: unreadable \.npy"):
        ds.read_gt(tmp_path / "gt.npy")
    with pytest.raises(DatasetError, match=r"gt\.npy: unreadable \.npy"):
        ds.read_array_2d(tmp_path / "gt.npy")


def test_one_pixel_high_prior_and_leading_axes(tmp_path: Path) -> None:
    np.save(tmp_path / "a.npy", np.ones((1, 7)))
    assert ds.read_array_2d(tmp_path / "a.npy").shape == (1, 7)
    np.save(tmp_path / "b.npy", np.ones((1, 1, 3, 4)))
    assert ds.read_array_2d(tmp_path / "b.npy").shape == (3, 4)


def test_eight_bit_sensor_depth_is_refused(tmp_path: Path) -> None:
    cv2.imwrite(str(tmp_path / "d.png"), np.full((4, 4), 200, np.uint8))
    with pytest.raises(DatasetError, match=r"d\.png: sensor depth must be a 16-bit PNG"):
        ds.read_depth_png(tmp_path / "d.png", 4000)
