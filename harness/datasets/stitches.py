"""The STITCHES layout: the paper's own recordings, and what the harness generates.

One text file per recording, no header, one row per 20 Hz step, 77 whitespace-
separated columns: the 76 JIGSAWS kinematic columns (per device, in the order master
left, master right, PSM left, PSM right: position 3, rotation matrix 9 row-major,
linear velocity 3, angular velocity 3, gripper angle 1; SI units) and in column 77 the
label. The writer puts the surgeme name there (Positioning, Push, Pull, Hand-off,
Other); the reader also takes a JIGSAWS G-code and maps it by the label strategy
(see `harness.datasets.labels`). Floats are written in Python's shortest round-trip
form, so write -> read gives the same numbers bit for bit.

Rows are consecutive steps, so a recording with gaps in its step numbers cannot be
stored and the writer refuses it. A file named `<Task>_<User><Trial>.txt` gives user
and trial as in JIGSAWS; any other name is user "unknown", trial = the file stem.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from controller.recognition.features import KINEMATIC_COLUMNS
from harness.atomic import write_atomic
from harness.datasets import DatasetError, Recording, parse_floats, rows
from harness.datasets.jigsaws import parse_name
from harness.datasets.labels import check_strategy, label_token, parse_label

STITCHES_COLUMNS = KINEMATIC_COLUMNS + 1
UNKNOWN_USER = "unknown"


def write_stitches(path: str | os.PathLike[str], recording: Recording) -> None:
    """Write one recording (consecutive 20 Hz steps) in the STITCHES layout, atomically
    (a reader or a crash never sees half a recording)."""
    if len(recording) > 1 and (np.diff(recording.steps) != 1).any():
        raise ValueError(f"{recording.name}: steps are not consecutive; the STITCHES layout has no time column")
    lines = [" ".join([*map(repr, row.tolist()), label_token(label)]) + "\n"
             for row, label in zip(recording.kinematics, recording.labels)]
    write_atomic(path, "".join(lines).encode("ascii"))


def read_stitches(path: str | os.PathLike[str], strategy: int = 2) -> Recording:
    """One STITCHES-layout recording; `strategy` maps G-code labels, if the file has any."""
    check_strategy(strategy)
    path = Path(path)
    kinematics, labels = [], []
    for line_no, tokens in rows(path, STITCHES_COLUMNS):
        kinematics.append(parse_floats(tokens[:KINEMATIC_COLUMNS], path, line_no))
        try:
            labels.append(int(parse_label(tokens[KINEMATIC_COLUMNS], strategy)))
        except ValueError as exc:
            raise DatasetError(f"{path}:{line_no}: column {STITCHES_COLUMNS}: {exc}") from None
    if not kinematics:
        raise DatasetError(f"{path}: no rows")
    try:
        _, user, trial = parse_name(path)
    except DatasetError:
        user, trial = UNKNOWN_USER, path.stem
    return Recording(path.stem, user, trial, np.array(kinematics), np.array(labels), np.arange(len(labels)))


def read_stitches_folder(folder: str | os.PathLike[str], strategy: int = 2) -> list[Recording]:
    """Every `*.txt` recording of a folder, by name."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DatasetError(f"{folder}: not a folder of STITCHES recordings")
    paths = sorted(folder.glob("*.txt"))
    if not paths:
        raise DatasetError(f"{folder}: no *.txt recordings")
    return [read_stitches(p, strategy) for p in paths]
