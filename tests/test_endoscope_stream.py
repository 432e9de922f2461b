"""The real `VideoCaptureSource` (cv2.VideoCapture, FFMPEG backend) reading the emulator:
its MJPEG stream over loopback HTTP, and a video file."""
from __future__ import annotations

import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import cv2
import numpy as np
import pytest

from controller.vision import MarkerTracker
from firmware_io.clock import MonotonicClock
from firmware_io.endoscope import CameraModel, VideoCaptureSource
from harness.vision_experiments import park_joints, view_joints
from harness.emulators.endoscope import EmulatedEndoscope, EndoscopeConfig, ScenePoses
from harness.emulators.mjpeg import MjpegServer
from harness.scene import Scene

SCENE = Scene()
CAMERA = CameraModel()


class _CountingClock:
    """An injected clock: each reading is the next integer, so stamps are checkable."""

    def __init__(self) -> None:
        self.readings = 0

    def now(self) -> float:
        self.readings += 1
        return float(self.readings)


def _frames(n: int) -> list[np.ndarray]:
    endoscope = EmulatedEndoscope(CAMERA, SCENE.T_world_camera, EndoscopeConfig(seed=1))
    q0 = view_joints(np.random.default_rng(3), SCENE, max_tilt_deg=40.0)
    return [endoscope.capture(k / 30, ScenePoses.from_joints(SCENE, q0 + 0.003 * k, park_joints(SCENE))).frame.image
            for k in range(n)]


def _read(source: VideoCaptureSource, count: int, timeout: float = 10.0) -> list:
    frames, deadline = [], time.monotonic() + timeout
    while len(frames) < count and time.monotonic() < deadline and not source.ended.is_set():
        frame = source.read()
        if frame is None:
            source.ended.wait(0.002)  # test-side polling of a real-time stream
            continue
        frames.append(frame)
    return frames


def test_video_capture_source_reads_the_mjpeg_stream_over_loopback() -> None:
    endoscope = EmulatedEndoscope(CAMERA, SCENE.T_world_camera, EndoscopeConfig(seed=1))
    q0 = view_joints(np.random.default_rng(3), SCENE, max_tilt_deg=40.0)
    images: list[np.ndarray] = []
    stop = threading.Event()
    with MjpegServer(quality=92) as server:
        assert server.url.startswith("http://127.0.0.1:")

        def publish() -> None:  # a camera at up to 100 Hz, PSM1 swaying
            k = 0
            while not stop.is_set():
                q = q0 + 0.01 * np.sin(k / 20.0)
                images.append(endoscope.capture(k / 30, ScenePoses.from_joints(SCENE, q, park_joints(SCENE))).frame.image)
                server.publish(images[-1])
                k += 1
                stop.wait(0.01)

        publisher = threading.Thread(target=publish, daemon=True)
        publisher.start()
        clock = _CountingClock()
        try:
            with VideoCaptureSource(server.url, clock, cv2.CAP_FFMPEG) as source:
                frames = _read(source, 20)
        finally:
            stop.set()
            publisher.join()
    assert len(frames) == 20
    sequences = [f.sequence for f in frames]
    assert sequences == sorted(set(sequences))  # newest only, never twice
    stamps = [f.timestamp for f in frames]
    assert stamps == sorted(stamps) and all(s == int(s) and 1 <= s <= clock.readings for s in stamps)
    # what arrives is the rendered image, through JPEG
    best = min(float(np.mean(np.abs(frames[-1].image.astype(int) - img.astype(int)))) for img in images[-40:])
    assert frames[-1].image.shape == (480, 640, 3) and best < 3.0
    tracker = MarkerTracker(CAMERA)
    results = [tracker.process(f) for f in frames[-5:]]
    assert all(r.board_seen and r.keydot_seen for r in results), [(r.board.reason, r.keydot.reason) for r in results]


def test_server_refuses_non_loopback_and_unknown_paths() -> None:
    with pytest.raises(ValueError, match="loopback"):
        MjpegServer(host="0.0.0.0")
    with MjpegServer() as server:
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(server.url.replace("stream.mjpg", "other"), timeout=5)
        assert err.value.code == 404


def test_video_capture_source_reads_a_file_and_refuses_what_it_cannot_open(tmp_path: Path) -> None:
    images = _frames(5)
    path = tmp_path / "endoscope.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (640, 480))
    assert writer.isOpened()
    for img in images:
        writer.write(img)
    writer.release()
    with VideoCaptureSource(str(path), MonotonicClock()) as source:
        assert source.ended.wait(10.0)  # a file ends; the newest frame stays readable once
        last = source.read()
        assert source.read() is None
    assert source.frames_received == 5 and last is not None and last.sequence == 4
    assert np.mean(np.abs(last.image.astype(int) - images[-1].astype(int))) < 3.0
    with pytest.raises(ConnectionError, match="could not open"):
        VideoCaptureSource(str(tmp_path / "missing.avi"), MonotonicClock())
