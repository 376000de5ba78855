"""Model files that are corrupt or truncated give one line naming the file, in every loader."""

import pytest

from reasan.artifacts import onnx_metadata, onnx_session
from reasan.errors import ReasanError


@pytest.fixture
def truncated_onnx(exported, tmp_path):
    data = (exported / "policy.onnx").read_bytes()
    bad = tmp_path / "policy.onnx"
    bad.write_bytes(data[: len(data) // 3])
    return bad


def test_truncated_and_garbage_files_are_one_line_errors(truncated_onnx, tmp_path):
    for path in (truncated_onnx, tmp_path / "garbage.onnx"):
        if not path.exists():
            path.write_bytes(b"\x00not a model")
        with pytest.raises(ReasanError, match="is not a valid ONNX model") as err:
            onnx_metadata(path)
        assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_missing_file_is_named(tmp_path):
    with pytest.raises(ReasanError, match="not found"):
        onnx_session(tmp_path / "nope.onnx")


def test_metadata_of_an_export(exported):
    meta = onnx_metadata(exported / "policy.onnx")
    assert meta["family"] == "loco" and len(meta["joint_names"]) == 12


@pytest.mark.parametrize("flag", ["--policy"])
def test_play_with_a_truncated_policy(truncated_onnx, flag, capsys):
    from reasan.cli import play as play_cli

    with pytest.raises(SystemExit) as exc:
        play_cli.main(["walk", flag, str(truncated_onnx)])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not a valid ONNX model" in err[0]
