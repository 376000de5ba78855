"""CLI outputs: paths checked before any work, strict JSON with seeds and model hashes, no silent overwrite."""

from __future__ import annotations

import hashlib
import json
import math

import pytest

from reasan.cli import bench as bench_cli
from reasan.cli import play as play_cli
from reasan.cli import train as train_cli
from reasan.cli.outputs import strict, write_json


@pytest.fixture(autouse=True)
def in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


@pytest.mark.parametrize("argv, expected", [
    (["walk", "--out", "r.txt"], "--out 'r.txt' must be a .json file"),
    (["walk", "--video", "v.txt"], "--video 'v.txt' must be a .mp4 file"),
    (["maze", "--plot", "p.jpg"], "--plot 'p.jpg' must be a .png file"),
    (["paper", "--results-md", "r.txt"], "--results-md 'r.txt' must be a .md file"),
    (["maze", "--episodes", "0"], "--episodes must be at least 1"),
    (["maze", "--seeds", "0"], "--seeds must be at least 1"),
    (["multirobot", "--robots", "0"], "--robots must be at least 1"),
    (["maze", "--episode-s", "-1"], "--episode-s must be positive"),
])
def test_play_checks_arguments_first(argv, expected, capsys, cli_error):
    assert expected in cli_error(play_cli.main, argv)


def test_output_inside_a_file_is_refused(tmp_path, capsys, cli_error):
    (tmp_path / "afile").write_text("x")
    msg = cli_error(play_cli.main, ["--scene", "maze", "--render", "afile/top.png"])
    assert "'afile' is a file, not a folder" in msg


def test_walk_json_is_strict_and_names_seed_and_model(exported, tmp_path, capsys):
    out = tmp_path / "new" / "tour.json"  # its folder is made before the run, and said
    play_cli.main(["walk", "--policy", str(exported / "policy.onnx"), "--seed", "3", "--out", str(out)])
    assert capsys.readouterr().out.startswith(f"made folder {tmp_path / 'new'} for --out\n")
    record = json.loads(out.read_text())  # json.loads accepts NaN; check the text too
    assert "NaN" not in out.read_text() and "Infinity" not in out.read_text()
    assert record["run"]["seed"] == 3 and record["run"]["scenario"] == "walk"
    digest = hashlib.sha256((exported / "policy.onnx").read_bytes()).hexdigest()
    assert record["run"]["models"]["loco"]["sha256"] == digest
    assert len(record["segments"]) > 0


@pytest.mark.parametrize("main, argv", [
    (play_cli.main, ["walk", "--out", "/proc/x.json"]),
    (play_cli.main, ["paper", "--results-md", "/proc/x.md"]),
    (bench_cli.main, ["pipeline", "--out", "/proc/x.json"]),
    (train_cli.main, ["fit-response", "--out", "/proc/x.json"]),
])
def test_an_output_that_cannot_be_written_is_refused_before_the_work(main, argv, capsys, cli_error):
    """It failed after the whole run, and the results were lost."""
    msg = cli_error(main, argv)
    assert f"{argv[-1]!r} cannot be written" in msg and "a folder you can write to" in msg
    assert capsys.readouterr().out == ""  # nothing ran


def test_an_output_writability_probe_leaves_files_as_they_were(tmp_path):
    from reasan.cli.outputs import check_output

    (tmp_path / "old.json").write_text("{}")
    check_output(tmp_path / "old.json", ".json", "--out")
    check_output(tmp_path / "new.json", ".json", "--out")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.json"] and (tmp_path / "old.json").read_text() == "{}"


def test_an_output_more_than_one_missing_folder_deep_is_refused(tmp_path, cli_error):
    """Any depth of missing folders was made silently."""
    msg = cli_error(play_cli.main, ["walk", "--out", "typo/deep/r.json"])
    assert "folder 'typo' does not exist; create it first" in msg
    assert list(tmp_path.iterdir()) == []


def test_strict_json_turns_non_finite_numbers_into_null(tmp_path):
    write_json(tmp_path / "x.json", {"a": float("nan"), "b": [1.0, float("inf")], "c": {"d": -math.inf}})
    assert json.loads((tmp_path / "x.json").read_text()) == {"a": None, "b": [1.0, None], "c": {"d": None}}
    assert strict((1, 2.5)) == [1, 2.5]


def test_bench_checks_counts_and_out_first(capsys, cli_error):
    assert "--num-worlds counts must be at least 1" in cli_error(bench_cli.main, ["raycast", "--num-worlds", "0"])
    assert "--out 'x.csv' must be a .json file" in cli_error(bench_cli.main, ["pipeline", "--out", "x.csv"])
    assert "unknown --backend 'gpu'" in cli_error(bench_cli.main, ["sim", "--backend", "gpu"])


def test_fit_response_does_not_replace_a_fit_by_default(exported, capsys, cli_error):
    (exported / "response.json").write_text("{}")
    try:
        msg = cli_error(train_cli.main, ["fit-response", "--loco", str(exported)])
        assert "exists; pass --out" in msg and (exported / "response.json").read_text() == "{}"
    finally:
        (exported / "response.json").unlink()


def test_every_cli_has_version_and_train_lists_tasks(capsys):
    for main in (play_cli.main, bench_cli.main, train_cli.main):
        with pytest.raises(SystemExit) as exc:
            main(["--version"] if main is not train_cli.main else ["loco", "--version"])
        assert exc.value.code == 0
        assert "0.1.0" in capsys.readouterr().out
    train_cli.main(["--list"])
    listed = capsys.readouterr().out
    assert listed.startswith("loco ") and "shield-stage2" in listed and "estimator" in listed


def test_paper_writes_where_readme_and_help_say(capsys):
    """README and --help said docs/results.md while paper-results.md was written in the working folder."""
    from pathlib import Path

    from reasan.eval import paper

    assert paper.DEFAULT_RESULTS_MD == Path("paper-results.md")
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    line = next(line for line in readme.splitlines() if line.startswith("reasan-play paper"))
    assert "paper-results.md" in line and "docs/results.md" not in line
    with pytest.raises(SystemExit):
        play_cli.main(["--help"])
    assert "paper-results.md" in capsys.readouterr().out.replace("\n", " ")


def test_paper_markdown_names_models_by_sha256_not_machine_paths():
    from reasan.artifacts import sha256_file
    from reasan.eval import paper, systems
    from reasan.paths import MODELS_DIR

    used = paper._models_used(systems.make_systems(["reasan", "rea"], MODELS_DIR))
    out = {"config": {"date": "today", "episodes": 1, "seeds": [0], "episode_s": {}, "onnx": False},
           "table_i": {}, "table_ii": {"hold": {}}, "models": used}
    md = paper.results_markdown(out, "reasan-play paper")
    assert str(MODELS_DIR) not in md and "/" + MODELS_DIR.parts[1] not in md  # no absolute path at all
    assert f"- `loco/policy.pt`: loco, sha256 {sha256_file(MODELS_DIR / 'loco' / 'policy.pt')}" in md
    assert f"- `nav/policy.pt`: nav, sha256 {sha256_file(MODELS_DIR / 'nav' / 'policy.pt')}" in md
