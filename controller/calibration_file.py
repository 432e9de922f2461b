"""The endoscope's calibration file: an OpenCV FileStorage file (YAML, JSON or XML).

What OpenCV's own calibration samples write and what `ciac-harness camera calibrate`
writes: `camera_matrix` (3x3), `dist_coeffs` (k1 k2 p1 p2 [k3]) and the image size
`image_width`, `image_height`. A bench file's `camera.calibration_file` names one.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from firmware_io.endoscope import CameraModel


def read_calibration(path: str | Path) -> tuple[np.ndarray, np.ndarray, tuple[int, int] | None]:
    """(K, dist with 5 entries, (width, height) or None) of a calibration file; ValueError naming
    the file and what is wrong."""
    path = str(path)
    if not Path(path).is_file():
        raise ValueError(f"{path!r}: no such calibration file")
    try:
        storage = cv2.FileStorage(path, cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError):  # OpenCV's parser error (its binding may wrap it in SystemError)
        raise ValueError(f"{path!r}: not an OpenCV FileStorage file (YAML/JSON/XML)") from None
    try:
        if not storage.isOpened():
            raise ValueError(f"{path!r}: not an OpenCV FileStorage file (YAML/JSON/XML)")
        K, dist = storage.getNode("camera_matrix").mat(), storage.getNode("dist_coeffs").mat()
        width, height = storage.getNode("image_width").real(), storage.getNode("image_height").real()
    finally:
        storage.release()
    if K is None or K.shape != (3, 3):
        raise ValueError(f"{path!r}: needs camera_matrix, a 3x3 matrix")
    if dist is None or dist.size not in (4, 5):
        raise ValueError(f"{path!r}: needs dist_coeffs, 4 or 5 numbers (k1 k2 p1 p2 [k3])")
    dist = np.append(dist.ravel(), [0.0] * (5 - dist.size))
    try:
        CameraModel(K=K, dist=dist)
    except ValueError as error:
        raise ValueError(f"{path!r}: {error}") from None
    size = (int(width), int(height)) if width > 0 and height > 0 else None
    return K.astype(float), dist.astype(float), size


def write_calibration(path: str | Path, camera: CameraModel, **figures: float) -> None:
    """`camera` as a calibration file (its format by the file's suffix), with any fit figures beside it."""
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    try:
        storage.write("image_width", camera.width)
        storage.write("image_height", camera.height)
        storage.write("camera_matrix", np.asarray(camera.K))
        storage.write("dist_coeffs", np.asarray(camera.dist).reshape(1, 5))
        for name, value in figures.items():
            storage.write(name, value)
    finally:
        storage.release()
