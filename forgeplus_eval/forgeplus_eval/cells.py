"""A sweep's cell: who sets the budget, who chooses the recoveries, the gripper, the part's
class and the fault. Its name (the fields joined by ``-``, the folder and ``cell`` of every
record) and its parsing both come from the fields."""
from __future__ import annotations

from typing import NamedTuple

__all__ = ["CELL_KEYS", "Cell"]


class Cell(NamedTuple):
    budget: str  # the budget setter: supervisor, or a labelled baseline
    recovery: str  # supervisor, a baseline, a fixed action or none
    gripper: str
    object_class: str
    disturbance: str

    @property
    def name(self) -> str:
        return "-".join(self)

    @classmethod
    def parse(cls, name: str) -> Cell | None:
        """The cell a name stands for (``None``: not a cell's name)."""
        parts = name.split("-")
        return cls(*parts) if len(parts) == len(cls._fields) else None


CELL_KEYS: tuple[str, ...] = Cell._fields
