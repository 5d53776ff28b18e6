"""The episode profiler refuses what it cannot run with a message, before any simulation."""

from __future__ import annotations

import pytest

from coordinator_node import profile_episode


def test_a_missing_task_file_or_an_unknown_method_is_refused(tmp_path, capsys):
    with pytest.raises(SystemExit) as err:
        profile_episode.main(["--task", str(tmp_path / "none.json")])
    assert err.value.code == 2 and "cannot read the task file" in capsys.readouterr().err
    task = tmp_path / "task.json"
    task.write_text("{}")
    with pytest.raises(SystemExit) as err:
        profile_episode.main(["--task", str(task), "--method", "oracle"])
    assert err.value.code == 2 and "not available" in capsys.readouterr().err
