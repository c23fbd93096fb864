"""The ``coachable`` command line: help on every subcommand, envs, demo."""

import json

import pytest
from PIL import Image

from coachable.cli import COMMANDS, main


@pytest.mark.parametrize("name", [c[0] for c in COMMANDS])
def test_every_subcommand_has_help(name, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([name, "--help"])
    assert exit_info.value.code == 0
    assert "usage: coachable " + name in capsys.readouterr().out


def test_envs_lists_metadata(capsys):
    assert main(["envs"]) == 0
    out = capsys.readouterr().out
    assert "mountain_car  (coachable/MountainCar-v0)" in out
    assert "68 ms" in out and "1200 ms (variants: 800 ms)" in out
    assert main(["envs", "--json", "--lang", "de"]) == 0
    data = json.loads(capsys.readouterr().out)
    taxi = next(e for e in data if e["name"] == "taxi")
    assert taxi["interaction_limit"] == 20 and taxi["veto"] is True
    assert [a["label"]["de"] for a in taxi["actions"]] == ["Hoch", "Rechts", "Runter", "Links"]


def test_demo_writes_an_animation_of_the_last_episode(tmp_path, capsys):
    assert (
        main(
            [
                "demo",
                "gridworld",
                "--algorithm",
                "advice",
                "--episodes",
                "2",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert out.count("episode ") == 3
    path = tmp_path / "gridworld-advice.gif"
    with Image.open(path) as gif:
        assert gif.n_frames >= 2
        assert gif.size == (12 * 48, 11 * 48)


def test_demo_rejects_an_unknown_env(capsys):
    with pytest.raises(SystemExit):
        main(["demo", "pong"])
    assert "invalid choice: 'pong'" in capsys.readouterr().err
