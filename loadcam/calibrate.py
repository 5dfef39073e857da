"""``loadcam calibrate``: the command around :mod:`loadcam.detect.calibrate`.

    loadcam calibrate --images DIR --board 9x6 --square-m 0.025 [--out FILE] [--config FILE]

Without ``--out`` the camera section is printed (YAML on stdout, the report on stderr).
With ``--out FILE`` the calibration's ``camera`` keys (``model``, ``image_size``,
``camera_matrix``, ``dist_coeffs``) are set in FILE and everything else in it — comments,
order, other keys — is kept (:mod:`loadcam.yamledit`); ``--config BASE`` starts from BASE
instead of FILE (FILE is then BASE with the new camera keys). A missing FILE is created with
just the camera section.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml

from loadcam.config import Config, ConfigError, load_config
from loadcam.detect.calibrate import (
    IMAGE_SUFFIXES,
    MIN_IMAGES_DEFAULT,
    Board,
    CalibrationError,
    ImageResult,
    calibrate_images,
    config_with_camera,
    image_files,
    parse_board,
    read_images,
)
from loadcam.errors import CliError
from loadcam.yamledit import write_config_keys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--images", required=True, metavar="DIR", help="folder of chessboard images"
    )
    parser.add_argument(
        "--board", required=True, metavar="COLSxROWS", help="inner corners of the board, e.g. 9x6"
    )
    parser.add_argument("--square-m", required=True, type=float, metavar="S", help="square side, m")
    parser.add_argument(
        "--out",
        metavar="FILE",
        help="set the camera keys in this vehicle YAML (comments and other keys kept; created "
        "when missing); default: print the camera section",
    )
    parser.add_argument(
        "--config",
        metavar="FILE",
        help="start from this vehicle config instead of --out's own contents",
    )
    parser.add_argument(
        "--every",
        type=int,
        default=1,
        metavar="N",
        help="use every Nth image (e.g. of a `loadcam record` run while the board moves)",
    )
    parser.add_argument(
        "--min-images",
        type=int,
        default=MIN_IMAGES_DEFAULT,
        metavar="N",
        help=f"fewest usable images (default {MIN_IMAGES_DEFAULT})",
    )


def run(args: argparse.Namespace) -> int:
    folder = Path(args.images)
    if not folder.is_dir():
        raise CliError(f"--images {folder} is not a folder")
    try:
        cols, rows = parse_board(args.board)
        board = Board(cols, rows, float(args.square_m))
    except CalibrationError as exc:
        raise CliError(str(exc)) from exc
    if args.min_images < 3:
        raise CliError(f"--min-images must be >= 3, got {args.min_images}")
    out = Path(args.out) if args.out else None
    template = Path(args.config) if args.config else out
    base = load_config(template) if template is not None and template.exists() else None
    if args.config and base is None:
        base = load_config(args.config)  # says why it cannot be read
    if args.every < 1:
        raise CliError(f"--every must be >= 1, got {args.every}")
    paths = image_files(folder)[:: args.every]
    if not paths:
        raise CliError(f"no image files ({', '.join(IMAGE_SUFFIXES)}) in {folder}")

    # Progress and the report go to stderr when the YAML goes to stdout.
    log = sys.stderr if out is None else sys.stdout
    print(
        f"calibrate: {len(paths)} images, board {cols}x{rows} inner corners, {board.square_m} m",
        file=log,
    )
    done = [0]

    def progress(r: ImageResult) -> None:
        done[0] += 1
        status = "board found" if r.found else f"SKIPPED: {r.reason}"
        print(f"  [{done[0]}/{len(paths)}] {r.name}: {status}", file=log, flush=True)

    try:
        calib = calibrate_images(
            read_images(paths), board, min_images=args.min_images, progress=progress
        )
    except CalibrationError as exc:
        raise CliError(str(exc)) from exc

    k = calib.camera_matrix
    print(
        f"RMS reprojection error {calib.rms_px:.3f} px over {calib.used} images; "
        f"fx {k[0, 0]:.2f} fy {k[1, 1]:.2f} cx {k[0, 2]:.2f} cy {k[1, 2]:.2f}; "
        f"dist {' '.join(f'{v:.5f}' for v in calib.dist_coeffs)}",
        file=log,
    )
    for r in calib.images:
        if r.found:
            print(f"  {r.name}: {r.rms_px:.3f} px", file=log)
        else:
            print(f"  {r.name}: skipped ({r.reason})", file=log)
    if base is not None and tuple(base.camera.image_size) != calib.image_size:
        print(
            f"WARNING: {template} had camera.image_size {base.camera.image_size}; "
            f"the images are {calib.image_size[0]}x{calib.image_size[1]} (written)",
            file=log,
        )
    config_with_camera(base or Config(), calib)  # validates the section
    section = calib.camera_section()
    header = (
        f"# loadcam calibrate --board {cols}x{rows} --square-m {board.square_m}: "
        f"RMS {calib.rms_px:.3f} px over {calib.used} images of {folder.name}/\n"
    )
    if out is None:
        sys.stdout.write(
            header + yaml.safe_dump({"camera": section}, sort_keys=False, default_flow_style=None)
        )
        return 0
    try:
        new_file = template is None or not template.exists()
        write_config_keys(out, "camera", section, template=template)
        if new_file:
            out.write_text(header + out.read_text(encoding="utf-8"), encoding="utf-8")
    except (ConfigError, OSError) as exc:
        raise CliError(str(exc)) from exc
    kept = "" if template is None or not template.exists() else f" (the rest of {template} kept)"
    print(f"wrote the camera keys to {out}{kept}", file=log)
    return 0
