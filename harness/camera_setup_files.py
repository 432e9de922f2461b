"""The files of `ciac-harness camera`: endoscope images, a poses file, the outputs.

The poses file (JSON) lists PSM1's held poses, one endoscope image each, paths relative
to the file: `{"poses": [{"image": "pose-01.png", "joints": [q1, q2, q3, q4, q5, q6]}, ...]}`
(joints in rad, q3 in m, as the PSM reports them). A missing or unreadable file, a bad
entry or an image that does not decode is `BadInput` naming the file and the entry.
"""
from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
import yaml

from controller.camera_setup import PoseView
from controller.registration import Registration
from harness.exit_status import BadInput

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def read_image(path: Path, where: str = "") -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise BadInput(f"{where or path}: {path} is not an image OpenCV can read")
    return image


def image_paths(arguments: Sequence[Path]) -> list[Path]:
    """The images named, a folder standing for the images in it (sorted by name)."""
    paths: list[Path] = []
    for argument in arguments:
        if argument.is_dir():
            inside = sorted(p for p in argument.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
            if not inside:
                raise BadInput(f"{argument}: a folder without images ({', '.join(IMAGE_SUFFIXES)})")
            paths += inside
        elif argument.is_file():
            paths.append(argument)
        else:
            raise BadInput(f"{argument}: no such image or folder")
    return paths


def read_poses(path: Path) -> list[PoseView]:
    """The held poses of a poses file (see the module docstring)."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise BadInput(f"{path}: cannot read the poses file: {error.strerror or error}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise BadInput(f"{path}: not a JSON poses file ({error})") from None
    entries = data.get("poses") if isinstance(data, dict) else None
    if not isinstance(entries, list) or not entries:
        raise BadInput(f"{path}: poses: expected a list of {{image, joints}} entries")
    views = []
    for index, entry in enumerate(entries):
        where = f"{path}: poses.{index}"
        if not isinstance(entry, dict) or set(entry) != {"image", "joints"}:
            raise BadInput(f"{where}: expected exactly the keys image and joints")
        joints = entry["joints"]
        if (not isinstance(joints, list) or len(joints) != 6
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in joints)):
            raise BadInput(f"{where}.joints: expected 6 finite numbers, got {joints!r}")
        if not isinstance(entry["image"], str) or not entry["image"]:
            raise BadInput(f"{where}.image: expected an image path")
        image = read_image(path.parent / entry["image"], f"{where}.image")
        views.append(PoseView(image, np.array(joints, dtype=float)))
    return views


def registration_yaml(registration: Registration, views: int, missed: int) -> str:
    """The registration as YAML: `T_camera_psm1` for the bench file's camera section, and its residuals."""
    rows = [[round(float(v), 12) for v in row] for row in registration.T_camera_psm]
    body = {"T_camera_psm1": rows,
            "residual_rms_mm": round(registration.position_rms * 1e3, 4),
            "residual_rms_deg": round(math.degrees(registration.rotation_rms), 4),
            "views": views, "keydot_missed": missed}
    return "# ciac-harness camera register: paste T_camera_psm1 into the bench file's camera section\n" + \
        yaml.safe_dump(body, sort_keys=False, default_flow_style=None)
