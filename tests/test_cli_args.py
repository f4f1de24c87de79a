from __future__ import annotations

import pytest

from lerobot_dcoda.cli.args import normalize_args, parse
from lerobot_dcoda.cli.main import main
from lerobot_dcoda.configs import RecordConfig


def test_dashed_and_underscored_flags_parse_the_same():
    a = parse(RecordConfig, ["--repo-id", "me/x", "--num-episodes", "7", "--overwrite"], prog="t")
    b = parse(RecordConfig, ["--repo_id=me/x", "--num_episodes=7", "--overwrite=true"], prog="t")
    assert a == b
    assert a.repo_id == "me/x" and a.num_episodes == 7 and a.overwrite is True


def test_no_prefix_turns_a_bool_off():
    assert normalize_args(RecordConfig, ["--no-depth"]) == ["--depth=false"]
    assert parse(RecordConfig, ["--no-depth"], prog="t").depth is False


def test_config_path_gives_defaults_and_flags_override(tmp_path):
    path = tmp_path / "rec.yaml"
    path.write_text("task: coordinated_lift_ball\nnum_episodes: 4\nrepo_id: me/from_file\n")
    cfg = parse(RecordConfig, ["--config_path", str(path), "--num-episodes", "9"], prog="t")
    assert cfg.repo_id == "me/from_file" and cfg.num_episodes == 9


def test_unknown_task_is_a_clear_error(tmp_path, capsys):
    rc = main(["record", "--task", "juggle", "--num-episodes", "1", "--root", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert rc == 1
    assert "Unknown task 'juggle'" in err and "coordinated_lift_ball" in err


def test_unknown_verb_lists_the_verbs(capsys):
    assert main(["frobnicate"]) == 2
    assert "record" in capsys.readouterr().err


@pytest.mark.parametrize("flag", ["--help", "-h"])
def test_verb_help_exits_cleanly(flag):
    with pytest.raises(SystemExit) as exc:
        main(["record", flag])
    assert exc.value.code == 0
