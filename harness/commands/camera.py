"""`ciac-harness camera calibrate|register`: the lab's endoscope setup (controller.camera_setup).

calibrate: ChArUco board images -> an OpenCV FileStorage calibration for the bench file's
`camera.calibration_file`. register: a poses file (PSM1 held still, one image and its
joints per pose) and that calibration -> `T_camera_psm1`, with the fit's residuals.
board: one image of the suture pad -> its `T_camera_task`, printed as the YAML of the bench's
`task` section.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from harness.cli_types import output_file


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("camera", help="calibrate the endoscope and register it to PSM1 (lab setup)")
    actions = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    calibrate = actions.add_parser("calibrate", help="intrinsics and distortion from ChArUco board images")
    calibrate.add_argument("images", type=Path, nargs="+", help="images of the phantom's board, or folders of them")
    calibrate.add_argument("--out", type=output_file, required=True, help="calibration file (.yaml or .json)")
    calibrate.set_defaults(func=_calibrate)
    reg = actions.add_parser("register", help="T_camera_psm1 from PSM1 held at N poses")
    reg.add_argument("--poses", type=Path, required=True, help="poses file (JSON: image and joints per pose)")
    reg.add_argument("--calibration", type=Path, required=True, help="calibration file from `camera calibrate`")
    reg.add_argument("--out", type=output_file, required=True, help="registration (YAML) to write")
    reg.set_defaults(func=_register)
    board = actions.add_parser("board", help="T_camera_task: the suture pad's board in one endoscope image")
    board.add_argument("image", type=Path, help="an endoscope image in which the whole board shows")
    board.add_argument("--calibration", type=Path, required=True, help="calibration file from `camera calibrate`")
    board.set_defaults(func=_board)


def _calibrate(args: argparse.Namespace) -> int:
    from controller.calibration_file import write_calibration
    from controller.camera_setup import SetupError, calibrate
    from harness.atomic import atomic_path
    from harness.camera_setup_files import image_paths, read_image
    from harness.exit_status import BadInput

    paths = image_paths(args.images)
    try:
        result = calibrate([read_image(p) for p in paths])
    except SetupError as error:
        raise BadInput(f"{args.images[0]}: {error}") from None
    with atomic_path(args.out) as partial:  # keeps the suffix, which picks FileStorage's format
        write_calibration(partial, result.camera, rms_px=result.rms_px, views_used=result.views_used)
    K = result.camera.K
    print(f"{result.views_used} of {len(paths)} views used; reprojection rms {result.rms_px:.3f} px; "
          f"fx {K[0, 0]:.1f} fy {K[1, 1]:.1f} cx {K[0, 2]:.1f} cy {K[1, 2]:.1f}; "
          f"dist {' '.join(f'{v:+.4f}' for v in result.camera.dist)}; wrote {args.out}")
    return 0


def _register(args: argparse.Namespace) -> int:
    from controller.camera_setup import SetupError, camera_from_file, register_views
    from controller.registration import RegistrationError
    from harness.atomic import write_atomic
    from harness.camera_setup_files import read_poses, registration_yaml
    from harness.exit_status import BadInput

    try:
        camera = camera_from_file(args.calibration)
    except SetupError as error:
        raise BadInput(str(error)) from None
    views = read_poses(args.poses)
    try:
        registration, missed = register_views(views, camera)
    except (SetupError, RegistrationError) as error:
        raise BadInput(f"{args.poses}: {error}") from None
    write_atomic(args.out, registration_yaml(registration, len(views), missed).encode())
    print(f"keydot seen in {len(views) - missed} of {len(views)} views; residual rms "
          f"{registration.position_rms * 1e3:.3f} mm, {registration.rotation_rms * 57.29578:.3f} deg; wrote {args.out}")
    return 0


def _board(args: argparse.Namespace) -> int:
    import yaml

    from controller.camera_setup import SetupError, board_pose, camera_from_file
    from harness.camera_setup_files import read_image
    from harness.exit_status import BadInput

    try:
        T = board_pose(read_image(args.image), camera_from_file(args.calibration))
    except SetupError as error:
        raise BadInput(f"{args.image}: {error}") from None
    rows = [[round(float(v), 12) for v in row] for row in T]
    print(yaml.safe_dump({"T_camera_task": rows}, sort_keys=False, default_flow_style=None), end="")
    return 0
