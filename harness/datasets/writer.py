"""A labelled STITCHES-layout dataset from simulated suturing (`ciac-harness dataset`).

`record` runs one traditional-teleoperation suture (an operator seed) and returns the 76
kinematic columns at 20 Hz with the ground-truth surgeme the simulated operator was
performing, as the paper's STITCHES recordings were made (traditional teleoperation only,
so a model trained on them never saw C-IAC's assistance). `write_run` writes it as
`DIR/Suture_<Operator><seed>.txt` atomically (whole or absent), reads it back with the
STITCHES reader and compares it bit for bit; `write_manifest` loads the folder through the
same `stitches:DIR` spec that `ciac-harness train --dataset stitches:DIR` takes and writes
`DIR/dataset.json`, each recording's seed, rows, label counts and run figures.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from controller.surgeme import Surgeme
from harness.atomic import write_atomic
from harness.datasets import DatasetError, Recording
from harness.datasets.labels import parse_label
from harness.datasets.stitches import read_stitches, write_stitches
from harness.scenarios import load_scenario
from harness.training.data import load_dataset


def recording_name(operator: str, seed: int) -> str:
    """`Suture_<Operator><seed>`: user and trial parse back as in JIGSAWS names."""
    return f"Suture_{operator.capitalize()}{seed:04d}"


def surgeme_labels(labels: Any) -> np.ndarray:
    """Surgeme indices from ints, Surgeme members or surgeme names."""
    values = list(labels)
    if values and isinstance(values[0], str):
        return np.array([int(parse_label(v, 2)) for v in values], dtype=np.int64)
    out = np.array([int(v) for v in values], dtype=np.int64)
    if out.size and (out.min() < 0 or out.max() >= len(Surgeme)):
        raise ValueError(f"labels outside the {len(Surgeme)} surgemes: {sorted(set(out.tolist()))}")
    return out


def to_recording(operator: str, seed: int, kinematics: Any, labels: Any) -> Recording:
    """A Recording of consecutive 20 Hz steps, named by `recording_name`."""
    name = recording_name(operator, seed)
    kin = np.asarray(kinematics, dtype=np.float64)
    if not np.isfinite(kin).all():
        raise ValueError(f"{name}: non-finite kinematics in {int((~np.isfinite(kin)).any(axis=1).sum())} rows")
    return Recording(name, operator.capitalize(), f"{seed:04d}", kin, surgeme_labels(labels), np.arange(len(kin)))


def record(job: tuple[str, str, int, int | None, float | None]) -> dict[str, Any]:
    """One traditional-teleoperation suture: its 20 Hz kinematics and labels and its figures."""
    from harness.suture.runner import run_suture

    name, operator, seed, throws, time_limit = job
    scenario = load_scenario(name)
    if time_limit is not None:
        scenario = scenario.model_copy(update={"time_limit": time_limit})
    result = run_suture(scenario, seed, controller="traditional", skill=operator, throws=throws)
    return {"name": recording_name(operator, seed), "operator": operator, "seed": seed, "kinematics": result.kinematics_20hz,
            "labels": result.labels_20hz, "completed": bool(result.completed),
            "throws_completed": int(result.throws_completed), "sim_time_s": float(result.sim_time_s),
            "real_time_factor": float(result.real_time_factor)}


def check_read_back(path: Path, recording: Recording) -> None:
    """The STITCHES reader gives back exactly what was written, or a DatasetError."""
    back = read_stitches(path)
    if not (np.array_equal(back.kinematics, recording.kinematics) and np.array_equal(back.labels, recording.labels)):
        raise DatasetError(f"{path}: reads back different from what was written")
    if (back.user, back.trial) != (recording.user, recording.trial):
        raise DatasetError(f"{path}: name parses as user {back.user!r} trial {back.trial!r}")


def write_run(out: Path, run: dict[str, Any]) -> dict[str, Any]:
    """Write one run's recording, read it back and check it; its manifest entry."""
    out.mkdir(parents=True, exist_ok=True)
    recording = to_recording(run["operator"], run["seed"], run["kinematics"], run["labels"])
    path = out / f"{recording.name}.txt"
    write_stitches(path, recording)  # atomic: whole or absent
    check_read_back(path, recording)
    counts = np.bincount(recording.labels, minlength=len(Surgeme))
    return {"file": path.name, "rows": len(recording), "labels": {s.label: int(counts[s]) for s in Surgeme},
            **{k: v for k, v in run.items() if k not in ("kinematics", "labels", "name", "operator")}}


def write_manifest(out: Path, entries: list[dict[str, Any]], meta: dict[str, Any]) -> dict[str, Any]:
    """Load the folder through the `stitches:DIR` spec `train` takes; write and return dataset.json."""
    loaded, _ = load_dataset(f"stitches:{out}", 2)
    manifest = {**meta, "recordings": entries, "folder_recordings": len(loaded)}
    write_atomic(out / "dataset.json", json.dumps(manifest, indent=2).encode())
    return manifest
