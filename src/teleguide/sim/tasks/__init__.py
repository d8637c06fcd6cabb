"""Task registry: one module per task, looked up by name."""

from __future__ import annotations

from teleguide.errors import check_name
from teleguide.sim.scene import SceneConfig
from teleguide.sim.tasks.base import Task
from teleguide.sim.tasks.box_open import BoxOpen
from teleguide.sim.tasks.cup_handover import CupHandover
from teleguide.sim.tasks.peg_insert import PegInsert
from teleguide.sim.tasks.pen_uncap import PenUncap

TASKS: dict[str, type[Task]] = {
    cls.name: cls for cls in (CupHandover, PenUncap, BoxOpen, PegInsert)
}


def get_task(name: str, scene: SceneConfig = SceneConfig()) -> Task:
    """A fresh task instance by name."""
    check_name("task", name, TASKS)
    return TASKS[name](scene)


def list_tasks() -> dict[str, str]:
    """Task name -> one-line description."""
    return {name: cls.description for name, cls in TASKS.items()}
