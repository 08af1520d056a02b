"""Bad input to the mission, missions and reproduce commands, and bad plan files: one line
on stderr, exit 2, no traceback, nothing written."""

from __future__ import annotations

import pytest

from semnav.cli import main


def _plan_files(tmp_path):
    files = {"folder": tmp_path / "plan_dir.yaml"}
    files["folder"].mkdir()
    files["binary"] = tmp_path / "binary.yaml"
    files["binary"].write_bytes(b"\xff\xfe\x00steps: [\x80\x81]")
    files["string_bearing"] = tmp_path / "string.yaml"
    files["string_bearing"].write_text("steps:\n- {start: approach_bridge, goal: on_bridge, bearing: north}\n")
    files["not_a_plan"] = tmp_path / "list.yaml"
    files["not_a_plan"].write_text("- 1\n- 2\n")
    files["other_map"] = tmp_path / "other.yaml"
    files["other_map"].write_text("map: somewhere\nmap_hash: 0123456789abcdef\nroute: [3, 0, 2, 105]\nsteps:\n"
                                  "- {start: approach_bridge, goal: on_bridge, bearing_deg: 0}\n")
    return files


BAD_ARGS = [
    ["missions", "--trials", "1000000000000", "--out", "{out}/m"],
    ["missions", "--trials", "0", "--out", "{out}/m"],
    ["missions", "--mission-seed", "-1", "--out", "{out}/m"],
    ["mission", "--index", "1000000000000"],
    ["mission", "--plan", "{plan}", "--start", "1,2,nan"],
    ["mission", "--plan", "{plan}", "--start", "1e308,2,0"],
    ["mission", "--plan", "{plan}", "--start", "1,2"],
    ["reproduce", "table1", "--trials", "1000000000000", "--out", "{out}"],
    ["reproduce", "heldout", "--workers", "0", "--out", "{out}"],
]


@pytest.mark.parametrize("argv", BAD_ARGS, ids=lambda a: " ".join(a[:3]))
def test_bad_arguments_are_refused_in_one_line(argv, tmp_path, capsys):
    plan = _plan_files(tmp_path)["string_bearing"]
    out = tmp_path / "out"
    try:
        code = main([a.format(out=out, plan=plan) for a in argv])
    except SystemExit as e:  # argparse refuses before the command runs
        code = e.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "Traceback" not in err[0]
    assert not out.exists()


@pytest.mark.parametrize("kind, message", [("folder", "is a folder"), ("binary", "not UTF-8"),
                                           ("string_bearing", "bearing and segment ids must be numbers"),
                                           ("not_a_plan", "needs a 'steps' list"),
                                           ("other_map", "the plan was drawn on map somewhere")])
def test_bad_plan_files_are_refused_in_one_line(kind, message, tmp_path, capsys):
    plan = _plan_files(tmp_path)[kind]
    code = main(["mission", "--plan", str(plan), "--start", "241,-30,-90"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0], err


def test_missions_in_a_world_file_equal_the_town_it_was_saved_from(tmp_path, capsys):
    import json

    world = tmp_path / "w.geojson"
    assert main(["world", "--town", "urban", "--seed", "3", "--out", str(world)]) == 0
    common = ["--kind", "short", "--trials", "4", "--method", "baseline"]
    assert main(["missions", "--world", str(world), *common, "--out", str(tmp_path / "file")]) == 0
    assert main(["missions", "--town", "urban", "--seed", "3", *common, "--out", str(tmp_path / "town")]) == 0
    capsys.readouterr()
    rows = [json.loads((tmp_path / f"{name}.json").read_text())["rows"] for name in ("file", "town")]
    assert rows[0] == rows[1] and rows[0][0]["short"]["n"] == 4
    assert main(["missions", "--world", str(tmp_path / "missing.geojson"), "--out", str(tmp_path / "x")]) == 2
    assert "no such file" in capsys.readouterr().err
