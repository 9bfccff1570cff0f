"""``pvtol import``: convert a Motive CSV export, a ROS 1 / ROS 2 bag or a simple NED CSV into an MCAP mocap log.

Argument parsing only: the work is :func:`tools.importers.import_file`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tools.importers import BAG_FRAMES, FORMATS


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "import",
        help="convert a Motive CSV, ROS 1/2 bag or NED CSV into an MCAP mocap log",
        description="Formats: motive (OptiTrack Motive CSV export with header information, 1.2x and Motive 3), "
        "rosbag2 (ROS 2 bag, sqlite3 or mcap storage, also one cut short by a killed recorder) and rosbag1 "
        "(ROS 1 .bag), with PoseStamped, PoseWithCovarianceStamped, TransformStamped, Odometry, TFMessage or "
        "mocap4r2 RigidBodies topics (ENU/FLU unless --frame), csv (t,x,y,z,qw,qx,qy,qz in NED/FRD, optional "
        "header and body column). The format is detected when not given. Warnings go to stderr.",
    )
    p.add_argument("file", type=Path, metavar="FILE", help="input file (a ROS 2 bag may be its directory)")
    p.add_argument("--out", "-o", type=Path, required=True, metavar="LOG.mcap", help="output mocap log")
    p.add_argument("--format", choices=FORMATS, default=None, help="input format (default: detect)")
    p.add_argument("--up", choices=("y", "z"), default=None,
                   help="up axis: of a Motive export (the CSV does not record it; default y, Motive's default); "
                   "for a bag, y = recorded in Motive's Y-up world (--frame yup), z = ROS ENU (the default)")
    p.add_argument("--frame", choices=BAG_FRAMES, default=None,
                   help="bags: the frame the poses are in (default enu, ROS REP 103; yup = Motive Y-up world, "
                   "zup = Z-up mocap world, ned = already NED/FRD)")
    p.add_argument("--body", action="append", default=None, metavar="OLD=NEW",
                   help="rename a body: Motive asset name, ROS topic, TF frame or derived name (repeatable)")
    p.add_argument("--start-time", default=None, metavar="TIME",
                   help="Motive/csv: capture time of the first frame, ISO 8601 (2024-05-14T15:24:18.123+02:00; "
                   "no offset = local time) or Unix seconds, instead of the file's Capture Start Time")
    p.add_argument("--allow-truncated", action="store_true",
                   help="Motive: import the complete frames of an export cut short (fewer frames than its Total "
                   "Exported Frames, or a torn last line) instead of refusing it")
    p.add_argument("--drop-backwards", action="store_true",
                   help="drop samples whose time goes backwards instead of refusing the file")
    p.add_argument("--encoding", default="utf-8", metavar="NAME",
                   help="text encoding of a CSV input (default utf-8; e.g. cp1252)")
    p.add_argument("--force", "-f", action="store_true", help="replace LOG.mcap if it exists")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    from tools.importers import ImportConfig, import_file, parse_renames
    from tools.importers.start_time import parse_start_time_option
    from tools.importers.textfile import check_encoding

    cfg = ImportConfig(
        source=args.file, out=args.out, format=args.format, up=args.up, frame=args.frame,
        rename=parse_renames(args.body), overwrite=args.force,
        start_time_ns=None if args.start_time is None else parse_start_time_option(args.start_time),
        allow_truncated=args.allow_truncated, drop_backwards=args.drop_backwards,
        encoding=check_encoding(args.encoding),
    )
    result = import_file(cfg)
    for w in result.warnings:
        print(f"warning: {w}", file=sys.stderr)
    print(result.summary())
    return 0
