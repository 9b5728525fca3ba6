"""``semgraph segment MAP.yaml|MAP.png -o LABELS.png``: grid room segmentation of a map.

Input is either a ROS ``map_server`` map (a YAML file naming the image, with ``resolution``,
``negate``, ``occupied_thresh``, ``free_thresh``) or a plain 8-bit image (white free, black
occupied; pixels above ``--free-threshold`` are free).  Output is a 16-bit PNG of the same size
and orientation as the map image: 0 = no room, 1..N rooms (default ``<map>_rooms.png`` next to the input),
plus a colour preview ``<output>_preview.png`` (one colour per room over the grey map) that any image viewer
shows -- the 16-bit label image itself looks black in a viewer.

YAML maps are read with :func:`semgraph.slam.map_io.read_map` when that module is available; otherwise
a minimal reader here applies the map_server rules (``p = (255 - v) / 255``, or ``v / 255`` with
``negate: 1``; free where ``p < free_thresh``).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "segment",
        help="segment an occupancy map into rooms (16-bit label PNG)",
        description="Grid room segmentation (opening, distance transform, room cores, watershed growing).",
    )
    p.add_argument("map", help="map_server YAML file or 8-bit map image (white free, black occupied)")
    p.add_argument("-o", "--output", default=None,
                   help="output 16-bit label PNG (0 = no room, 1..N rooms; default: MAP_rooms.png next to the map)")
    p.add_argument("--no-preview", action="store_true", help="do not write the colour preview OUTPUT_preview.png")
    p.add_argument("--resolution", type=float, default=None,
                   help="metres per pixel for a plain image (default 0.05; YAML maps give their own)")
    p.add_argument("--free-threshold", type=int, default=250,
                   help="plain images: grey level above which a pixel is free (default 250)")
    p.add_argument("--delta", type=float, default=None,
                   help="fixed core threshold in metres (default: chosen per map by the room-count energy)")
    p.add_argument("--min-room-area", type=float, default=None, help="smallest room core area in m^2")
    p.set_defaults(func=handler)


def _read_yaml_minimal(path: Path):
    """(free mask in image orientation, resolution) from a map_server YAML, without semgraph.slam.map_io."""
    import numpy as np
    import yaml

    from semgraph.cli import CLIError
    from semgraph.datasets.ipa import read_grey

    try:
        meta = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f":{mark.line + 1}" if mark is not None else ""
        raise CLIError(f"{path}{line}: invalid YAML ({exc})") from exc
    if not isinstance(meta, dict):
        raise CLIError(f"{path}: a map_server YAML must be a mapping of keys")
    for key in ("image", "resolution"):
        if key not in meta:
            raise CLIError(f"{path}: missing key '{key}'")
    try:
        res = float(meta["resolution"])
        free_t = float(meta.get("free_thresh", 0.196))
        negate = int(meta.get("negate", 0))
    except (TypeError, ValueError) as exc:
        raise CLIError(f"{path}: key 'resolution', 'free_thresh' or 'negate' is not a number") from exc
    image_path = Path(meta["image"])
    if not image_path.is_absolute():
        image_path = path.parent / image_path
    img = read_grey(image_path).astype(np.float64)
    p = img / 255.0 if negate else (255.0 - img) / 255.0
    return p < free_t, res


def read_free_space(path: Path, resolution: float | None, free_threshold: int):
    """(free mask ``(H, W)`` bool in image orientation, resolution m/px) of a YAML map or an image.

    OpenCV failures (a header declaring more than OpenCV's 2^30-pixel limit, a truncated file) become a
    :class:`~semgraph.cli.CLIError` naming the file."""
    import cv2

    from semgraph.cli import CLIError

    if not path.exists():
        raise CLIError(f"{path} does not exist")
    try:
        return _read_free_space(path, resolution, free_threshold)
    except cv2.error as exc:
        reason = str(exc).strip().splitlines()[-1].split("error: ")[-1]
        if "CV_IO_MAX_IMAGE_PIXELS" in reason:
            reason = "the image header declares more pixels than OpenCV reads (2^30); too large or corrupt"
        raise CLIError(f"{path}: cannot read the map image: {reason}") from None
    except MemoryError:
        raise CLIError(f"{path}: the map image is too large to hold in memory") from None


def _read_free_space(path: Path, resolution: float | None, free_threshold: int):
    import numpy as np

    from semgraph.datasets.ipa import read_grey

    if path.suffix.lower() in (".yaml", ".yml"):
        try:
            from semgraph.slam import map_io  # written by the SLAM layer; optional here
        except ImportError:
            map_io = None
        if map_io is not None and hasattr(map_io, "read_map"):
            grid = map_io.read_map(path)
            if hasattr(grid, "free_mask") and hasattr(grid, "resolution"):
                free = np.asarray(grid.free_mask())[::-1]  # grid rows grow with y; images store the top first
                return free, float(grid.resolution)
        return _read_yaml_minimal(path)
    img = read_grey(path)
    return img > free_threshold, (0.05 if resolution is None else float(resolution))


def handler(args: argparse.Namespace) -> int:
    import cv2
    import numpy as np

    from semgraph.cli import CLIError
    from semgraph.topology.segmentation import SegmentationParams, segment_rooms
    from semgraph.viz.segmentation import room_label_preview

    free, res = read_free_space(Path(args.map), args.resolution, args.free_threshold)
    out = Path(args.output) if args.output else Path(args.map).with_name(Path(args.map).stem + "_rooms.png")
    if out.suffix.lower() != ".png":
        raise CLIError(f"output {out} must be a .png file (16-bit labels)")
    if not free.any():
        raise CLIError(f"{args.map}: the map has no free cells")
    kw = {}
    if args.delta is not None:
        kw["delta"] = args.delta
    if args.min_room_area is not None:
        kw["min_core_area"] = args.min_room_area
    seg = segment_rooms(free, res, SegmentationParams(**kw))
    if seg.n_rooms > 65535:
        raise CLIError(f"{seg.n_rooms} rooms do not fit a 16-bit label image")
    if not cv2.imwrite(str(out), seg.labels.astype(np.uint16)):
        raise CLIError(f"could not write {out}")
    written = [out]
    if not args.no_preview:
        preview = out.with_name(out.stem + "_preview.png")
        if not cv2.imwrite(str(preview), room_label_preview(seg.labels, free)):
            raise CLIError(f"could not write {preview}")
        written.append(preview)
    print(f"{args.map}: {seg.n_rooms} rooms (core threshold {seg.delta:.2f} m, {res:g} m/px) -> "
          + ", ".join(str(p) for p in written))
    return 0
