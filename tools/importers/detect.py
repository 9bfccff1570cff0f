"""Guess the format of an input file for ``pvtol import`` (when ``--format`` is not given)."""

from __future__ import annotations

from pathlib import Path

from tools.importers.bag_messages import MCAP_MAGIC, ROSBAG1_MAGIC

VICON_SECTIONS = ("objects", "trajectories", "segments", "joints", "model outputs", "devices")
"""First line of a Vicon Nexus CSV export (the section) or of a Vicon Tracker one (``Objects``)."""
VICON_HINT = (
    "is a Vicon Nexus/Tracker CSV export, which pvtol import does not read: its rotations are helical or Euler angles "
    "whose convention depends on the export settings. Stream the system live instead (Vicon DataStream), or convert "
    "the segment poses to t,x,y,z,qw,qx,qy,qz in NED/FRD and import that with --format csv"
)


def detect_format(path: str | Path) -> str:
    """``motive``, ``rosbag2``, ``rosbag1`` or ``csv``; ``ValueError`` naming the file when it is none of them."""
    path = Path(path)
    if path.is_dir():
        if (path / "metadata.yaml").is_file() or any(path.glob("*.db3")) or any(path.glob("*.mcap")):
            return "rosbag2"
        raise ValueError(f"{path}: a directory that is not a ROS 2 bag (no metadata.yaml, .db3 or .mcap inside)")
    with open(path, "rb") as f:
        head = f.read(4096)
    if head.startswith(ROSBAG1_MAGIC):
        return "rosbag1"
    if head.startswith(b"SQLite format 3\x00"):
        return "rosbag2"
    if head.startswith(MCAP_MAGIC):
        if b"pvtol.MocapPose" in head:
            raise ValueError(f"{path}: already a pvtol mocap log (replay it directly)")
        return "rosbag2"
    text = head.decode("utf-8-sig", errors="replace")
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    first = lines[0] if lines else ""
    cells = [c.strip().strip('"').lower() for c in first.split(",")]
    if cells and cells[0] == "format version":
        return "motive"
    if "optitrack export data" in text.lower() or (cells and cells[0] in ("comment", "info") and "frame" in text):
        raise ValueError(f"{path}: an OptiTrack export from before Motive (Arena / Tracking Tools), which pvtol "
                         "import does not read; open the take in Motive and export it as CSV with header information")
    if (cells and cells[0] in VICON_SECTIONS and len([c for c in cells if c]) == 1) or any(
            ln.lower().startswith("frame,sub frame") for ln in lines[:8]):
        raise ValueError(f"{path}: {VICON_HINT}")
    if len(cells) >= 8 or (cells and cells[0] in ("t", "time", "body")):
        return "csv"
    raise ValueError(
        f"{path}: line 1 is neither a Motive CSV metadata row ('Format Version,...') nor a t,x,y,z,qw,qx,qy,qz "
        "header; give --format"
    )
