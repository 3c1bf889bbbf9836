"""Task specs and the task library (method-level: no simulator)."""

import pytest

from tether.errors import ConfigError
from tether.tasks import PLAY_TASKS, TaskLibrary


def test_every_state_leaves_a_task():
    lib = TaskLibrary.default()
    for fruit in ("table", "shelf", "bowl"):
        for cont in ("table", "shelf"):
            if fruit == "bowl" and cont == "shelf":
                continue
            assert lib.available({"fruit": fruit, "container": cont})


def test_library_from_toml(tmp_path):
    p = tmp_path / "lib.toml"
    p.write_text('[tasks.put]\ninstruction = "put it in"\npreconditions = {fruit = "table"}\n'
                 'effects = {fruit = "bowl"}\ndemos = ["data/demos"]\n')
    lib = TaskLibrary.from_toml(p)
    assert lib.names == ["put"] and lib.demos["put"] == ["data/demos"]
    p.write_text('[tasks.put]\ninstruction = "x"\npreconditions = {fruit = "table"}\n')
    with pytest.raises(ConfigError, match=r"tasks\.put\.effects: missing"):
        TaskLibrary.from_toml(p)


def test_play_task_specs_say_what_they_move_and_where():
    by = {t.name: t for t in PLAY_TASKS}
    t = by["pineapple-table-bowl"]
    assert (t.role, t.source, t.target) == ("fruit", "table", "bowl") and not t.places_on_surface
    assert by["bowl-table-shelf"].places_on_surface and by["bowl-table-shelf"].requires_empty_container
    assert by["pineapple-bowl-table"].preconditions == {"fruit": "bowl", "container": "table"}
    with pytest.raises(ConfigError, match="unknown task"):
        TaskLibrary.default().get("juggle")
