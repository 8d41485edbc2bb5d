"""The command line as a new user meets it: wrong output paths, typos and odd inputs are
one line on stderr (``glassrecon CMD: error: ...``, exit code 2) naming what is wrong, found
before the work starts, never a traceback."""

from __future__ import annotations

import errno
from pathlib import Path

import pytest

from app.cli import main

from .conftest import STEMS


@pytest.fixture(scope="module")
def sequence(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 4-frame lobby sequence in a folder whose name has a space and a non-ASCII letter,
    corrected and mapped (the map made with unknown space free, so a path exists)."""
    root = tmp_path_factory.mktemp("seq") / "lobby ü"
    assert main(["synth-seq", str(root), "--frames", "4", "--seed", "1", "--width", "80",
                 "--height", "60"]) == 0
    assert main(["map", str(root), "--voxel", "0.05", "--extent", "-0.5", "-0.5", "6.8", "8.4"]) == 0
    return root


@pytest.fixture
def a_file(tmp_path: Path) -> Path:
    f = tmp_path / "afile"
    f.write_text("not a folder")
    return f


def _one_line_error(capsys: pytest.CaptureFixture[str], cmd: str, *needles: str) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    last = err.splitlines()[-1]
    assert last.startswith(f"glassrecon {cmd}: error: "), err
    for n in needles:
        assert n in last, (n, last)
    return last


def test_file_outputs_under_a_file_or_onto_a_folder_are_one_line_errors(
    dataset_dir: Path, sequence: Path, a_file: Path, tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    folder = tmp_path / "a folder"
    folder.mkdir()
    stem = STEMS[0]
    raw = dataset_dir / "sensor_depths" / f"{stem}.png"
    prior = dataset_dir / "priors" / "synthetic-depth" / f"{stem}.npy"
    grid = sequence / "nav" / "raw" / "map.yaml"
    scene = sequence / "nav_scene.json"
    cases: list[tuple[str, list[str | Path], str]] = [
        ("export-ply", [dataset_dir, stem, "--out", a_file / "x.ply"], "--out"),
        ("export-ply", [dataset_dir, stem, "--out", folder], "--out is a folder"),
        ("align", ["--raw", raw, "--prior", prior, "--out", a_file / "x.npy"], "--out"),
        ("eval", [dataset_dir, "--prior", "synthetic-depth", "--json", a_file / "r.json"], "--json"),
        ("eval", [dataset_dir, "--prior", "synthetic-depth", "--csv", folder], "--csv is a folder"),
        ("plan", [grid, "--scene", scene, "--unknown", "free", "--out", a_file / "p.png"], "--out"),
        ("plan", [grid, "--scene", scene, "--unknown", "free", "--compare", folder], "--compare"),
    ]
    for cmd, args, needle in cases:
        assert main([cmd, *[str(a) for a in args]]) == 2, (cmd, args)
        _one_line_error(capsys, cmd, needle)
    # found before the work: eval printed no table, plan wrote no path next to the map
    assert not (grid.parent / "path.png").exists()


def test_folder_outputs_that_are_files_or_under_a_file_are_one_line_errors(
    dataset_dir: Path, sequence: Path, a_file: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    cases: list[tuple[str, list[str | Path]]] = [
        ("groundtruth", [dataset_dir, "--out", a_file]),
        ("groundtruth", [dataset_dir, "--out", a_file / "gt"]),
        ("correct", [sequence, "--prior", "synthetic-depth", "--out", a_file]),
        ("map", [sequence, "--out", a_file / "m"]),
        ("synth", [a_file / "new", "--count", "1", "--seed", "0"]),
        ("synth-seq", [a_file / "new", "--frames", "1", "--seed", "0"]),
        ("export", [dataset_dir, a_file / "out"]),
    ]
    for cmd, args in cases:
        assert main([cmd, *[str(a) for a in args]]) == 2, (cmd, args)
        _one_line_error(capsys, cmd, str(a_file.name))
    assert not (dataset_dir / "groundtruth_report.json").exists()


def test_a_file_the_system_refuses_is_one_line(dataset_dir: Path, monkeypatch: pytest.MonkeyPatch,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    """A read-only folder or a full disk shows only when writing (root passes any permission
    check, so the refusal is simulated): the file and the reason, exit code 2."""
    from glassrecon_core.io import ply

    def refuse(path: object, *a: object, **k: object) -> None:
        raise PermissionError(errno.EACCES, "Permission denied", str(path))

    monkeypatch.setattr(ply, "atomic_write", refuse)
    out = dataset_dir / "ro" / "x.ply"
    assert main(["export-ply", str(dataset_dir), STEMS[0], "--out", str(out)]) == 2
    _one_line_error(capsys, "export-ply", str(out), "Permission denied")


def test_groundtruth_names_a_mistyped_stem(dataset_dir: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    """Not "no sample has an annotation" (they all have one): the stem that is not there."""
    assert main(["groundtruth", str(dataset_dir), "--stems", STEMS[0], "synth_9999"]) == 2
    _one_line_error(capsys, "groundtruth", "unknown sample(s): synth_9999")
    assert not (dataset_dir / "groundtruth_report.json").exists()
    assert main(["groundtruth", str(dataset_dir), "--stems", STEMS[1]]) == 0


def test_synth_seq_next_commands_paste_into_a_shell(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """The printed next steps run as printed, also for a folder name with a space."""
    import shlex

    out = tmp_path / "my lobby"
    assert main(["synth-seq", str(out), "--frames", "4", "--seed", "1", "--width", "80",
                 "--height", "60"]) == 0
    lines = capsys.readouterr().out.splitlines()
    nxt = [ln.strip().removeprefix("next:").strip() for ln in lines[2:]]
    commands = [shlex.split(c) for line in nxt for c in line.split(";")]
    assert [c[:2] for c in commands] == [["glassrecon", "correct"], ["glassrecon", "map"],
                                         ["glassrecon", "map"], ["glassrecon", "plan"]]
    assert commands[0][2] == str(out) and commands[3][2] == str(out / "nav" / "raw" / "map.yaml")
    for argv in commands[:2]:
        assert main(argv[1:]) == 0, argv
    assert (out / "nav" / "raw" / "map.yaml").is_file()


def test_map_with_no_surface_says_why_and_writes_nothing(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    """Two frames that overlap too little: no voxel passes --min-weight 1. Was: "mesh.ply:
    Open3D could not write the PLY" after the map folder was made."""
    seq = tmp_path / "short"
    assert main(["synth-seq", str(seq), "--frames", "2", "--seed", "3", "--width", "80",
                 "--height", "60"]) == 0
    capsys.readouterr()
    assert main(["map", str(seq)]) == 2
    _one_line_error(capsys, "map", "no surface", "--min-weight 1")
    assert not (seq / "nav").exists()
    assert main(["map", str(seq), "--min-weight", "0"]) == 0
    assert (seq / "nav" / "raw" / "mesh.ply").is_file()


def test_plan_names_the_map_a_start_does_not_fit(sequence: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    grid = sequence / "nav" / "raw" / "map.yaml"
    assert main(["plan", str(grid), "--start", "-50", "0", "--goal", "1", "1"]) == 2
    _one_line_error(capsys, "plan", f"{grid}: start (-50.000, 0.000) is outside the map")


def test_a_depth_scale_of_zero_or_less_is_refused_by_every_command(
    dataset_dir: Path, sequence: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    """0 was read as "not given" (groundtruth, correct, map ran with the JSON's scale) and a
    negative scale skipped every sample of eval one by one."""
    cases: list[tuple[str, list[str | Path]]] = [
        ("groundtruth", [dataset_dir]),
        ("eval", [dataset_dir, "--prior", "synthetic-depth"]),
        ("export-ply", [dataset_dir, STEMS[0], "--out", tmp_path / "x.ply"]),
        ("correct", [sequence, "--prior", "synthetic-depth", "--out", tmp_path / "c"]),
        ("map", [sequence, "--out", tmp_path / "m"]),
    ]
    for scale in ("0", "-1", "nan"):
        for cmd, args in cases:
            assert main([cmd, *[str(a) for a in args], "--depth-scale", scale]) == 2, (cmd, scale)
            _one_line_error(capsys, cmd, "--depth-scale must be positive")
    assert not (dataset_dir / "groundtruth_report.json").exists()
    assert not any((tmp_path / n).exists() for n in ("x.ply", "c", "m"))


def test_load_sample_does_not_read_a_zero_depth_scale_as_not_given(dataset_dir: Path) -> None:
    from glassrecon_core.errors import DatasetError
    from glassrecon_core.io.dataset import load_sample

    with pytest.raises(DatasetError, match="depth_scale must be positive"):
        load_sample(dataset_dir, STEMS[0], depth_scale=0.0)


def test_map_on_a_device_open3d_lacks_is_one_line(sequence: Path, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """Was a RuntimeError traceback ("Unimplemented device") for CUDA:0 on a CPU build, and a
    multi-line message with colour codes for a misspelt device."""
    import open3d as o3d

    devices = {"foo": 'Invalid device type "foo"', "SYCL:0": "Open3D device 'SYCL:0'"}
    if not o3d.core.cuda.is_available():
        devices["CUDA:0"] = "use CPU:0"
    for device, needle in devices.items():
        assert main(["map", str(sequence), "--device", device, "--out", str(tmp_path / "m")]) == 2
        line = _one_line_error(capsys, "map", needle)
        assert "\x1b" not in line and ".cpp:" not in line, line
    assert not (tmp_path / "m").exists()


def test_a_mistyped_option_is_reported_by_its_command_with_a_hint(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Was "glassrecon: error: unrecognized arguments" (no command named, no hint)."""
    cases = [
        (["prior", "d", "--model", "m.onnx", "--preset", "dav2", "--name", "n", "--input_size", "5"],
         "glassrecon prior: error: unrecognized arguments: --input_size 5", "--input-size"),
        (["users", "list", "--dataset", "d", "--rolle", "admin"], "glassrecon users list: error:", None),
        (["users", "add", "ann", "--dataset", "d", "--role", "admin", "--tokn"],
         "glassrecon users add: error:", None),
        (["synth", "out", "--count", "1", "--seed", "0", "stray"],
         "glassrecon synth: error: unrecognized arguments: stray", None),
    ]
    for argv, start, hint in cases:
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2
        last = capsys.readouterr().err.strip().splitlines()[-1]
        assert last.startswith(start), last
        if hint:
            assert f"did you mean {hint}?" in last, last
