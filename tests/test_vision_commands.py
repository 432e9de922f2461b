"""The vision subcommands end to end, small: pybullet PSMs, renderer, tracker, registration,
through `ciac-harness` itself (`harness.cli.main`)."""
from __future__ import annotations

import json
from pathlib import Path

from harness.cli import main


def test_vision_accuracy_writes_the_table_and_vision_beats_kinematics(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    out = tmp_path / "table.json"
    assert main(["vision-accuracy", "--poses", "16", "--calibration-poses", "12", "--seed", "3", "--json", str(out)]) == 0
    fig = json.loads(out.read_text())
    assert fig["vision"]["n"] == 16 and fig["kinematics"]["n"] == 16
    vision, kin = fig["vision"]["mean"], fig["kinematics"]["mean"]
    assert all(vision[a] < 0.5 for a in ("x_mm", "y_mm", "z_mm"))
    assert all(vision[a] < 1.0 for a in ("roll_deg", "pitch_deg", "yaw_deg"))
    assert sum(kin[a] for a in ("x_mm", "y_mm", "z_mm")) > sum(vision[a] for a in ("x_mm", "y_mm", "z_mm"))
    assert fig["registration"]["true_joints"]["error_mm"] < 1.0
    assert "kinematics, cable stretch" in capsys.readouterr().out


def test_vision_occlusion_fully_hidden_is_never_detected(tmp_path: Path) -> None:
    out = tmp_path / "occlusion.json"
    assert main(["vision-occlusion", "--frames", "25", "--fractions", "0", "1", "--seed", "2", "--json", str(out)]) == 0
    clear, hidden = json.loads(out.read_text())["levels"]
    assert hidden["board_detected"] == 0.0 and hidden["keydot_detected"] == 0.0 and hidden["detected_when_wholly_hidden"] == 0
    assert clear["detected_when_unoccluded"][0] == 1.0 and clear["board_detected"] == 1.0
