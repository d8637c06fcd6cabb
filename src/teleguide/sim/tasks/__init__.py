"""Task registry: one module per task, looked up by name.

The paper's ten tasks (its Table I, in its order and two groups) are named in
:data:`PAPER_TASKS`; :func:`paper_tasks` gives those this registry has. ``peg_insert``
is not one of them and stays available beside them.
"""

from __future__ import annotations

from teleguide.errors import check_name
from teleguide.sim.scene import SceneConfig
from teleguide.sim.tasks.base import Task
from teleguide.sim.tasks.bowl_open import BowlOpen
from teleguide.sim.tasks.box_open import BoxOpen
from teleguide.sim.tasks.cup_handover import CupHandover
from teleguide.sim.tasks.granular_scoop import SoybeanScoop
from teleguide.sim.tasks.peg_insert import PegInsert
from teleguide.sim.tasks.pen_uncap import PenUncap
from teleguide.sim.tasks.spoon_grasp import SpoonGrasp
from teleguide.sim.tasks.water_pour import WaterPour

TASKS: dict[str, type[Task]] = {
    cls.name: cls
    for cls in (
        CupHandover,
        PenUncap,
        BoxOpen,
        PegInsert,
        SpoonGrasp,
        BowlOpen,
        WaterPour,
        SoybeanScoop,
    )
}


# The paper's Table I, in its order: Group 1 (basic), then Group 2 (interactive).
PAPER_TASKS = (
    "towel_fold",
    "pen_uncap",
    "water_pour",
    "box_open",
    "cup_handover",
    "bowl_open",
    "spoon_grasp",
    "salt_scoop",
    "rice_scoop",
    "soybean_scoop",
)
GROUPS = {1: "Group 1: basic manipulation", 2: "Group 2: interactive fine-grained manipulation"}


def group_of(name: str) -> int | None:
    """The paper's group of a registered task (None: not one of the paper's)."""
    check_name("task", name, TASKS)
    return TASKS[name].group


def paper_tasks() -> tuple[str, ...]:
    """The paper's tasks this registry has, in the paper's order."""
    return tuple(name for name in PAPER_TASKS if name in TASKS)


def get_task(name: str, scene: SceneConfig = SceneConfig()) -> Task:
    """A fresh task instance by name."""
    check_name("task", name, TASKS)
    return TASKS[name](scene)


def list_tasks() -> dict[str, str]:
    """Task name -> one-line description."""
    return {name: cls.description for name, cls in TASKS.items()}
