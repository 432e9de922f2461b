"""Recordings in Foxglove's schemas, read back with mcap's own reader: every channel under
its named schema, an endoscope JPEG the tracker finds the board in, transforms that compose
to the ground-truth tool pose, the needle, the surgeme and C-IAC's lambda per axis typed."""
from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader
from scipy.spatial.transform import Rotation

from controller.vision import MarkerTracker
from firmware_io.endoscope import CameraModel, Frame
from harness import cli
from harness.recording import RECORDING, read_recording
from harness.report_pictures import CONTACT_SHEET, LAMBDA_TIMELINE, draw_detections, moments, write_pictures
from harness.reaching.runner import run_scenario
from harness.scenarios import load_scenario
from harness.suture.runner import run_suture

LAYOUT = Path(__file__).parents[1] / "docs" / "foxglove" / "ciac-run.json"
FOXGLOVE = {"/tf": "foxglove.FrameTransforms", "/endoscope/image": "foxglove.CompressedImage",
            "/endoscope/annotations": "foxglove.ImageAnnotations", "/scene": "foxglove.SceneUpdate",
            "/log": "foxglove.Log"}
TYPED = {"/psm1/measured_js": "ciac.JointState", "/psm2/setpoint_js": "ciac.JointState",
         "/psm1/supervisor": "ciac.SupervisorState", "/events": "ciac.Event", "/vision/psm1": "ciac.Vision"}


@pytest.fixture(scope="module")
def reaching(tmp_path_factory):
    out = tmp_path_factory.mktemp("reach")
    scenario = load_scenario("target-reaching-camera").model_copy(update={"time_limit": 2.0})
    run_scenario(scenario, seed=1, out_dir=out, controller="ciac")
    return scenario, out / RECORDING


def _matrix(transform: dict) -> np.ndarray:
    T = np.eye(4)
    q = transform["rotation"]
    T[:3, :3] = Rotation.from_quat([q["x"], q["y"], q["z"], q["w"]]).as_matrix()
    T[:3, 3] = [transform["translation"][k] for k in "xyz"]
    return T


def test_every_channel_carries_its_named_schema_as_mcap_reads_it(reaching):
    _, path = reaching
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {c.topic: (summary.schemas[c.schema_id].name, summary.schemas[c.schema_id].encoding,
                             c.message_encoding) for c in summary.channels.values()}
    for topic, name in FOXGLOVE.items():
        assert schemas[topic] == (name, "protobuf", "protobuf"), topic
    for topic, name in {**TYPED, "/ciac/psm1": "ciac.Ciac"}.items():
        assert schemas[topic] == (name, "jsonschema", "json"), topic
    assert all(name != "ciac.Json" for name, _, _ in schemas.values())  # no topic left untyped
    ciac = json.loads(next(s.data for s in summary.schemas.values() if s.name == "ciac.Ciac"))
    assert ciac["properties"]["lambda_axis"] == {"type": "array", "items": {"type": "number"}, "minItems": 3,
                                                 "maxItems": 3}
    assert read_recording(path).schemas["/tf"] == ("foxglove.FrameTransforms", "protobuf")


def test_a_recorded_endoscope_image_decodes_to_a_frame_the_tracker_finds_the_board_in(reaching):
    scenario, path = reaching
    back = read_recording(path)
    images = [(t, p) for topic, t, p in back.messages if topic == "/endoscope/image"]
    assert 19 <= len(images) <= 21  # 10 Hz of 2 s
    t, image = images[5]
    assert image["format"] == "jpeg" and image["frame_id"] == "camera"
    pixels = cv2.imdecode(np.frombuffer(base64.b64decode(image["data"]), np.uint8), cv2.IMREAD_COLOR)
    assert pixels.shape == (scenario.endoscope.height, scenario.endoscope.width, 3)
    seen = MarkerTracker(CameraModel().scaled(pixels.shape[1], pixels.shape[0])).process(Frame(pixels, t, 0), t)
    assert seen.board_seen and seen.board.corners >= 12
    annotations = [p for topic, _, p in back.messages if topic == "/endoscope/annotations"]
    texts = [text["text"] for a in annotations for text in a["texts"]]
    assert any(text.startswith("board: seen") for text in texts) and any(text.startswith("keydot:") for text in texts)
    assert any(len(a["points"]) and len(a["points"][0]["points"]) == 24 for a in annotations)  # all ChArUco corners


def test_a_traditional_run_records_the_endoscope_with_no_tracker_behind_it(tmp_path):
    """Traditional teleoperation reads no marker: its controller has no camera, yet the
    recording has the endoscope's frames (10 Hz) and truth (30 Hz), and no vision topics."""
    scenario = load_scenario("target-reaching-camera").model_copy(update={"time_limit": 1.0})
    run_scenario(scenario, seed=1, out_dir=tmp_path, controller="traditional")
    back = read_recording(tmp_path / RECORDING)
    counts = {topic: sum(m[0] == topic for m in back.messages)
              for topic in ("/endoscope/image", "/endoscope/truth", "/vision/psm1", "/endoscope/annotations")}
    assert 9 <= counts["/endoscope/image"] <= 11 and 29 <= counts["/endoscope/truth"] <= 31
    assert counts["/vision/psm1"] == counts["/endoscope/annotations"] == 0
    truth = [p for topic, _, p in back.messages if topic == "/endoscope/truth"]
    assert max(t["board_hidden"] for t in truth) < 0.5  # the board shows in what was drawn


def test_transforms_compose_to_the_ground_truth_tool_pose(reaching):
    _, path = reaching
    back = read_recording(path)
    truth = {(topic, t): np.asarray(p["T"]) for topic, t, p in back.messages if topic.endswith("/tool_world_truth")}
    checked = 0
    for topic, t, payload in back.messages:
        if topic != "/tf":
            continue
        frames = {(f["parent_frame_id"], f["child_frame_id"]): _matrix(f) for f in payload["transforms"]}
        for arm in (1, 2):
            T = frames[("world", f"psm{arm}_base")] @ frames[(f"psm{arm}_base", f"psm{arm}_tool")]
            T_truth = truth[(f"/psm{arm}/tool_world_truth", t)]
            assert np.abs(T[:3, 3] - T_truth[:3, 3]).max() < 1e-9
            assert np.abs(T[:3, :3] - T_truth[:3, :3]).max() < 1e-9
            measured = frames.get((f"psm{arm}_base", f"psm{arm}_tool_measured"))
            if measured is not None:  # the encoders' forward kinematics: within a millimetre of the truth
                assert np.linalg.norm((frames[("world", f"psm{arm}_base")] @ measured)[:3, 3] - T_truth[:3, 3]) < 1e-3
            checked += 1
        assert {"camera", "task"} <= {child for parent, child in frames if parent == "world"}
    assert checked == 2 * 100  # 50 Hz of 2 s, both arms


def test_lambda_per_axis_and_the_paradigm_are_recorded_typed(reaching):
    _, path = reaching
    records = [p for topic, _, p in read_recording(path).messages if topic == "/ciac/psm1"]
    assert len(records) > 90
    assert all(len(r["lambda_axis"]) == 3 and isinstance(r["paradigm_label"], str) for r in records)
    assert max(r["lambda"] for r in records) > 0.0


@pytest.fixture(scope="module")
def suture(tmp_path_factory):
    out = tmp_path_factory.mktemp("suture")
    scenario = load_scenario("four-throw-suture").model_copy(update={"time_limit": 1.0})
    run_suture(scenario, seed=1, controller="ciac", out_dir=out, throws=1, record_images=0.0)
    return read_recording(out / RECORDING)


def test_a_suture_recording_holds_the_needle_the_surgeme_and_the_joints(suture):
    back = suture
    assert back.schemas["/scene/needle"] == ("foxglove.SceneUpdate", "protobuf")
    assert back.schemas["/surgeme"] == ("ciac.Surgeme", "json") and back.schemas["/psm1/measured_js"][0] == "ciac.JointState"
    assert "/endoscope/image" not in back.schemas  # --record-images 0
    needles = [p for topic, _, p in back.messages if topic == "/scene/needle"]
    body = needles[-1]["entities"][0]["lines"][0]["points"]
    assert len(body) == 25 and needles[-1]["entities"][0]["frame_id"] == "task"
    surgemes = [p for topic, _, p in back.messages if topic == "/surgeme"]
    assert surgemes[0]["truth_label"] == "Positioning" and surgemes[0]["throw"] == 1
    assert set(surgemes[0]["probabilities"]) == {"Positioning", "Push", "Pull", "Hand-off", "Other"}


@pytest.mark.parametrize("rate", ["-1", "nan", "inf"])
def test_a_bad_image_rate_is_refused_in_one_line_and_writes_nothing(tmp_path, capsys, rate):
    out = tmp_path / "report"
    assert cli.main(["run", "target-reaching", "--record-images", rate, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "argument --record-images: expected a finite number >= 0" in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def _layout_topics(node) -> set[str]:
    """Every topic a Foxglove layout names (in topic fields, message paths and topic maps)."""
    found = set()
    if isinstance(node, dict):
        for key, value in node.items():
            if isinstance(value, str) and value.startswith("/"):
                found.add(re.split(r"[.\[]", value)[0])
            if key in ("topics", "annotations") and isinstance(value, dict):
                found |= set(value)
            found |= _layout_topics(value)
    elif isinstance(node, list):
        for value in node:
            found |= _layout_topics(value)
    return found


def test_the_foxglove_layout_shows_the_five_panels_on_channels_that_runs_record(reaching, suture):
    layout = json.loads(LAYOUT.read_text())
    assert {panel.split("!")[0] for panel in layout["configById"]} == {"3D", "Image", "Plot", "StateTransitions",
                                                                     "RosOut"}
    topics = _layout_topics(layout["configById"])
    assert {"/endoscope/image", "/endoscope/annotations", "/ciac/psm1", "/surgeme", "/log", "/scene/needle"} <= topics
    recorded = set(read_recording(reaching[1]).schemas) | set(suture.schemas)
    assert topics <= recorded, topics - recorded


def _annotation(t: float, board: str, keydot: str) -> dict:
    meta = {"capture_ns": str(round(t * 1e9)), "board": board, "keydot": keydot}
    return {"metadata": [{"key": k, "value": v} for k, v in meta.items()], "points": [], "texts": []}


def test_the_moments_that_matter_are_the_first_detection_the_occlusions_and_the_surgeme_changes():
    annotations = [_annotation(0.1, "not found", "not found"), _annotation(0.15, "seen", "not found"),
                   _annotation(0.2, "seen", "seen"), _annotation(0.3, "seen", "fewer than 4 corners"),
                   _annotation(0.4, "seen", "seen")]
    surgemes = [(0.0, 0), (0.25, 0), (0.35, 1), (0.45, 1)]
    assert [(m.time, m.label) for m in moments(annotations, surgemes)] == [
        (0.15, "first detection (board)"), (0.2, "keydot seen again"), (0.3, "keydot lost: fewer than 4 corners"),
        (0.35, "Positioning -> Push"), (0.4, "keydot seen again")]


def test_the_report_pictures_draw_the_detections_on_the_recorded_frames(reaching, tmp_path):
    _, path = reaching
    assert write_pictures(path, tmp_path) == [CONTACT_SHEET, LAMBDA_TIMELINE]
    for name in (CONTACT_SHEET, LAMBDA_TIMELINE):
        picture = cv2.imread(str(tmp_path / name))
        assert picture is not None and min(picture.shape[:2]) > 300
    back = read_recording(path)
    annotation = next(p for topic, _, p in back.messages if topic == "/endoscope/annotations" and p["points"])
    capture = int(next(kv["value"] for kv in annotation["metadata"] if kv["key"] == "capture_ns")) / 1e9
    image = next(p for topic, t, p in back.messages if topic == "/endoscope/image" and abs(t - capture) < 1e-9)
    frame = cv2.imdecode(np.frombuffer(base64.b64decode(image["data"]), np.uint8), cv2.IMREAD_COLOR)
    drawn = draw_detections(frame, annotation)
    corner = annotation["points"][0]["points"][0]
    x, y = round(corner["x"]), round(corner["y"])
    assert tuple(drawn[y, x]) == (51, 230, 26) and tuple(frame[y, x]) != (51, 230, 26)  # a green dot on the corner
