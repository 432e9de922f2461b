"""The suture needle in the emulated endoscope: drawn where the camera model puts its arc,
hidden below the tissue, depth-sorted against the keydot plate, deterministic."""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from controller import markers
from firmware_io.endoscope import CameraModel
from harness.lockstep.camera_link import LockstepCamera
from harness.vision_experiments import park_joints, view_joints
from harness.emulators.endoscope import EmulatedEndoscope, EndoscopeConfig, ImageOutlines, ScenePoses
from harness.lockstep.rig import build_rig
from harness.reaching.runner import _start_joints, _to_world
from harness.scenarios import load_scenario
from harness.scene import Scene
from harness.suture.needle import Needle, NeedleGeometry
from harness.suture.needle_view import STEEL, NeedleView, above, in_view

SCENE = Scene()
CAMERA = CameraModel()
T_CAMERA_TASK = np.linalg.inv(SCENE.T_world_camera) @ SCENE.T_world_task
POSES = ScenePoses.from_joints(SCENE, view_joints(np.random.default_rng(0), SCENE), park_joints(SCENE))


def _endoscope() -> EmulatedEndoscope:
    return EmulatedEndoscope(CAMERA, SCENE.T_world_camera, EndoscopeConfig(seed=7))


def _needle(T_world_needle: np.ndarray) -> Needle:
    needle = Needle(NeedleGeometry(), np.linalg.inv(SCENE.T_world_task), np.zeros(3))
    needle.T_world_needle = T_world_needle
    return needle


def _pose(rotvec_deg, position) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(np.radians(rotvec_deg)).as_matrix()
    T[:3, 3] = position
    return T


def _pixels_task(points_task: np.ndarray) -> np.ndarray:
    return CAMERA.project((T_CAMERA_TASK[:3, :3] @ points_task.T).T + T_CAMERA_TASK[:3, 3])


def _steel(image: np.ndarray, px: np.ndarray, tolerance: float = 14.0) -> np.ndarray:
    """Whether each pixel (N x 2, rounded) has the needle's colour."""
    u, v = np.rint(px).astype(int).T
    return np.abs(image[v, u].astype(float) - np.array(STEEL)).max(axis=1) <= tolerance


def _dense(points: np.ndarray, n: int = 20) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n, endpoint=False)[:, None, None]
    return (points[:-1] + t * (points[1:] - points[:-1])).reshape(-1, points.shape[1])


def test_the_arc_is_drawn_where_the_camera_model_projects_it() -> None:
    needle = _needle(_pose([0, 0, 0], [0.05, 0.03, 0.01]))  # flat, 1 cm above the tissue, clear of the tools
    bare = _endoscope().capture(0.0, POSES).frame.image
    image = _endoscope().capture(0.0, POSES, [NeedleView(needle)]).frame.image
    px = _pixels_task(needle.body_task())
    assert _steel(image, px).sum() >= 23 and _steel(bare, px).sum() == 0
    centre = _pixels_task(np.array([(needle.T_task_world @ needle.T_world_needle @ np.append(NeedleGeometry().centre, 1))[:3]]))
    assert np.linalg.norm(px - centre, axis=1).min() > 25  # the circle's centre lies 12 mm from the wire
    assert not _steel(image, centre)[0]
    # the ribbon is the wire's width: about 800 px * 0.6 mm / 0.2 m = 2.4 px, never under 1.5 px
    changed = np.abs(image.astype(int) - bare.astype(int)).max(axis=2) > 40
    length = np.linalg.norm(np.diff(px, axis=0), axis=1).sum()
    assert 1.5 <= changed.sum() / length <= 4.0


def test_the_part_inside_the_tissue_is_not_drawn() -> None:
    needle = _needle(_pose([0, 35, 0], [0.05, 0.025, 0.002]))  # tilted: one side dips 5 mm into the tissue
    arc = needle.body_task()
    bare = _endoscope().capture(0.0, POSES).frame.image
    image = _endoscope().capture(0.0, POSES, [NeedleView(needle)]).frame.image
    shown = above(arc, arc[:, 2])
    assert len(shown) == 1 and np.abs(shown[0][[0, -1], 2]).min() < 1e-12  # cut at the interpolated crossing of z = 0
    visible_px = _pixels_task(_dense(shown[0]))
    px = _pixels_task(arc)
    clear = np.array([np.linalg.norm(visible_px - p, axis=1).min() > 5.0 for p in px])
    deep = (arc[:, 2] < -0.001) & clear
    high = arc[:, 2] > 0.001
    high[[0, -1]] = False  # the ends are cut square: their pixel is half covered
    assert deep.sum() >= 5 and high.sum() >= 5
    assert not _steel(image, px[deep]).any() and _steel(image, px[high]).mean() > 0.9
    u, v = np.rint(px[deep]).astype(int).T
    assert np.abs(image[v, u].astype(int) - bare[v, u].astype(int)).max() <= 16  # the tissue, sensor noise aside


def test_cut_runs_and_both_ends_of_a_needle_through_the_tissue() -> None:
    runs = above(np.array([[0.0, 0, 1], [1, 0, -1], [2, 0, -1], [3, 0, 1]]), np.array([1.0, -1, -1, 1]))
    assert [r.tolist() for r in runs] == [[[0, 0, 1], [0.5, 0, 0]], [[2.5, 0, 0], [3, 0, 1]]]
    assert above(np.zeros((3, 3)) - 1, -np.ones(3)) == []
    # the needle through the tissue, its plane upright across the wound (x_N along y, y_N down): both ends show
    T = np.eye(4)
    T[:3, :3] = [[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]
    T[:3, 3] = [0.05, -0.03, 0.010]
    needle = _needle(T)
    arc = needle.body_task()
    assert arc[:, 2].min() < -0.001 and arc[0, 2] > 0 and arc[-1, 2] > 0
    view = NeedleView(needle)
    outlines = ImageOutlines(CAMERA, T_CAMERA_TASK, np.zeros((4, 2)), None, 0.0, (0.01, 1.0, 1.0))
    assert len(above(arc, arc[:, 2])) == 2 and len(view.pieces(outlines)) >= 2
    image = _endoscope().capture(0.0, POSES, [view]).frame.image
    assert _steel(image, _pixels_task(arc[[1, -2]])).all()


def test_nothing_visible_and_points_behind_the_camera() -> None:
    outlines = ImageOutlines(CAMERA, T_CAMERA_TASK, np.zeros((4, 2)), None, 0.0, (0.01, 0.6, 0.45))
    buried = NeedleView(_needle(_pose([0, 0, 0], [0.05, 0.03, -0.02])))
    behind = NeedleView(_needle(SCENE.T_world_camera @ _pose([0, 0, 0], [0.0, 0.0, -0.05])))
    assert buried.pieces(outlines) == [] and behind.pieces(outlines) == []
    bare = _endoscope().capture(0.0, POSES).frame.image
    assert np.array_equal(_endoscope().capture(0.0, POSES, [buried, behind]).frame.image, bare)
    # an arc through the near plane: only its part in front is kept, cut at the plane
    P = np.array([[0.0, 0.0, 0.05], [0.0, 0.001, 0.02], [0.0, 0.002, -0.01], [0.0, 0.003, 0.03]])
    runs = in_view(P, (0.01, 0.6, 0.45))
    assert len(runs) == 2 and runs[0][-1, 2] == np.float64(0.01) and np.isclose(runs[1][0, 2], 0.01)
    straddling = NeedleView(_needle(SCENE.T_world_camera @ _pose([90, 0, 0], [0.0, 0.0, 0.012])))
    pieces = straddling.pieces(outlines)
    assert pieces and all(np.isfinite(poly).all() and depth >= 0.01 for depth, poly in pieces)


def _across_keydot(distance_from_plate: float) -> Needle:
    """A needle whose plane faces the camera, its grasp point on the keydot's line of sight,
    `distance_from_plate` farther from the camera than the keydot (negative: nearer)."""
    T_camera_keydot = np.linalg.inv(SCENE.T_world_camera) @ POSES.T_world_tool1 @ markers.T_TOOL1_KEYDOT
    centre = T_camera_keydot[:3, 3]
    ray = centre / np.linalg.norm(centre)
    x = np.cross(ray, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(ray, x), ray])
    T[:3, 3] = centre + distance_from_plate * ray
    return _needle(SCENE.T_world_camera @ T)


def test_a_needle_across_the_keydot_hides_it_only_when_in_front_of_the_plate() -> None:
    clear = _endoscope().capture(0.0, POSES).truth
    front = _endoscope().capture(0.0, POSES, [NeedleView(_across_keydot(-0.03))])
    behind = _endoscope().capture(0.0, POSES, [NeedleView(_across_keydot(+0.01))])
    assert clear.keydot_hidden == 0.0
    assert 0.03 < front.truth.keydot_hidden < 0.5
    assert behind.truth.keydot_hidden == 0.0
    marker_px = CAMERA.project((np.linalg.inv(SCENE.T_world_camera) @ POSES.T_world_tool1 @ markers.T_TOOL1_KEYDOT)[None, :3, 3])
    assert _steel(front.frame.image, marker_px)[0] and not _steel(behind.frame.image, marker_px)[0]


def test_rendering_twice_gives_identical_images() -> None:
    view = NeedleView(_needle(_pose([35, 0, 0], [0.05, 0.025, 0.002])))
    a = _endoscope().capture(0.0, POSES, [view]).frame.image
    b = _endoscope().capture(0.0, POSES, [view]).frame.image
    assert a.tobytes() == b.tobytes()
    assert a.tobytes() != _endoscope().capture(0.0, POSES).frame.image.tobytes()


def test_the_lockstep_camera_draws_the_occluders_it_is_given() -> None:
    scenario = load_scenario("target-reaching-camera")
    joints = _start_joints(scenario, _to_world(scenario, scenario.task.start))
    rig = build_rig(scenario, 4, joints)
    try:
        needle = _needle(_pose([0, 35, 0], [0.05, 0.025, 0.002]))  # over the board
        plain, drawn = LockstepCamera(scenario, rig, 4), LockstepCamera(scenario, rig, 4, occluders=[NeedleView(needle)])
        for camera in (plain, drawn):
            camera.step(0.0)
        bare, image = plain.endoscope.read().image, drawn.endoscope.read().image
        arc = needle.body_task()
        high = arc[1:-1][arc[1:-1, 2] > 0.001]
        u, v = np.rint(_pixels_task(high)).astype(int).T
        assert len(high) >= 5 and _steel(image, _pixels_task(high)).all()
        assert (np.abs(image[v, u].astype(int) - bare[v, u].astype(int)).max(axis=1) > 100).sum() >= 4  # over black squares
        assert drawn.endoscope.log[-1].board_hidden > plain.endoscope.log[-1].board_hidden + 0.005
        assert drawn.endoscope.log[-1].faults == plain.endoscope.log[-1].faults == ()  # the needle is no fault
    finally:
        rig.close()
