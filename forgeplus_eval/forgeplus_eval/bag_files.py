"""Moving an episode's bag folder so that the folder and the MCAP file inside agree.

A rosbag2 bag is a folder holding ``<folder name>.mcap`` and ``metadata.yaml``, which names
that file. The sweep moves each episode's bag from its graph's work folder (named by the
graph's own episode count) to its final name in ``--out`` (named by the sweep's episode
index); the file inside and the metadata's references are renamed with it.
"""
from __future__ import annotations

import shutil
from pathlib import Path

from .files import write_atomic

__all__ = ["move_bag"]


def move_bag(src: Path, dest: Path) -> Path:
    """Move the bag folder ``src`` to ``dest`` and rename its storage file(s) ``<src.name>*`` to
    ``<dest.name>*``, in ``metadata.yaml`` too; ``dest``."""
    src, dest = Path(src), Path(dest)
    shutil.move(str(src), str(dest))
    old, new = src.name, dest.name
    if old == new:
        return dest
    for f in sorted(dest.glob(f"{old}*.mcap")):
        f.rename(dest / (new + f.name[len(old):]))
    meta = dest / "metadata.yaml"
    if meta.exists():
        write_atomic(meta, meta.read_text().replace(f"{old}.mcap", f"{new}.mcap"))
    return dest
