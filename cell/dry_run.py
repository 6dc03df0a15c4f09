"""A dry run: the pick-lift routine in the simulated cell, physics deciding success.

`dry_run(DryRunSetup(...)) -> Report` builds the MuJoCo cell with one object from the
library (or a mesh file) at a seeded resting pose, the simulated devices (through the
same factories as the real ones), and runs `PickLiftRoutine` on them. Success needs the
object to rise with the grippers and both grippers to hold it through the hold.

Faults can be injected (`SIM_FAULTS`) to check that the routine catches each.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cell.errors import RoutineError
from cell.pick_lift_options import PickLiftOptions
from cell.stages import Fault, Stage

if TYPE_CHECKING:  # the planner, perception and physics load in the functions: `cell --help` stays fast
    from cell.pick_lift import GraspSource
    from cell.report import Report
    from planning.planner_options import PlannerOptions
    from robots.cell_model import CellModel
    from sim_cell.objects.sim_object import SimObject
    from sim_cell.sim_cell import SimCell

DEFAULT_OBJECT = "tote"
MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf")
MESH_SIZE = 0.6  # [m] largest extent an imported mesh is scaled to

SIM_FAULTS: tuple[str, ...] = ("gripper_empty", "object_slip", "camera_empty", "arm_stop")
"""Injectable faults and the routine fault each must produce (see `EXPECTED_FAULT`)."""

EXPECTED_FAULT: dict[str, tuple[Stage, Fault]] = {
    "gripper_empty": (Stage.GRASP_CHECK, Fault.GRIPPER_EMPTY),
    "object_slip": (Stage.LIFT, Fault.OBJECT_SLIPPED),
    "camera_empty": (Stage.CAPTURE, Fault.CAMERA_EMPTY),
    "arm_stop": (Stage.APPROACH, Fault.ARM_STOPPED),
}


@dataclass(frozen=True)
class DryRunSetup:
    """What to simulate.

    object: a family of `sim_cell.objects.FAMILIES` or a mesh file path.
    seed: picks the object instance and its pose (and seeds noise and sampling).
    grasp_source: "model" (the network), "analytic" (antipodal + DA2 quality from the
        observed cloud alone, as on the real cell), "oracle" (antipodal + DA2 quality on
        the simulator's true mesh and com; simulation only), "auto" (the model if its
        checkpoint exists, else analytic), or any callable points -> `GraspCandidates`.
    fault: one of `SIM_FAULTS` to inject, or None.
    planner_options: of the planner and of the grasp source's deployability filter (None:
        the defaults with the planner seeded by `seed`, as `cell plan --seed` does).
    """

    object: str = DEFAULT_OBJECT
    seed: int = 0
    grasp_source: str | GraspSource = "auto"
    checkpoint: str | None = None
    fault: str | None = None
    camera_noise: bool = True
    options: PickLiftOptions = field(default_factory=PickLiftOptions)
    planner_options: PlannerOptions | None = None

    def planner(self) -> PlannerOptions:
        """The planner options this run uses."""
        from planning.planner_options import PlannerOptions

        return PlannerOptions(seed=self.seed) if self.planner_options is None else self.planner_options


@dataclass(frozen=True)
class SimScene:
    """The simulated world of a dry run and what it was built from."""

    world: SimCell
    obj: SimObject
    T_world_object: np.ndarray
    cell: CellModel


def load_object(spec: str, seed: int) -> SimObject:
    """A `SimObject` from a family name or a mesh file path."""
    from sim_cell.objects import FAMILIES, load_mesh_object, make_object

    path = Path(spec)
    if path.suffix.lower() in MESH_SUFFIXES or path.is_file():
        if not path.is_file():
            raise RoutineError(f"mesh file {spec!r} does not exist")
        return load_mesh_object(path, MESH_SIZE)
    if spec not in FAMILIES:
        raise RoutineError(f"--object {spec!r} is neither a mesh file nor a family. Families: {list(FAMILIES)}")
    return make_object(spec, seed)


def build_scene(spec: str, seed: int, cell: CellModel | None = None) -> SimScene:
    """The MuJoCo cell with object `spec` (family or mesh) number `seed` at a seeded table pose."""
    from robots import load_cell
    from sim_cell.placement import random_table_pose
    from sim_cell.sim_cell import SimCell

    cell = load_cell() if cell is None else cell
    obj = load_object(spec, seed)
    T = random_table_pose(obj, np.random.default_rng(seed), cell.config)
    world = SimCell(cell, obj, T)
    world.advance(0.2)  # let it settle on the table
    return SimScene(world, obj, T, cell)


def fault_injector(world: SimCell, fault: str | None) -> Callable[[str], None]:
    """An `on_stage` callback that injects `fault` into `world` at the right moment."""
    if fault is not None and fault not in SIM_FAULTS:
        raise RoutineError(f"fault {fault!r} does not exist. Available faults: {list(SIM_FAULTS)}")

    def on_stage(stage: str) -> None:
        if fault == "camera_empty" and stage == "capture":
            world.blank_cameras = True
        elif fault == "gripper_empty" and stage == "close":
            away = np.eye(4)  # onto the floor, out of reach
            away[:3, 3] = (2.0, 0.0, -world.cell.config.table.height + 0.01)
            world.move_object(away)
        elif fault == "object_slip" and stage == "lift":
            world.call_when(lambda w: w.object_lift() > 0.01, lambda w: w.set_object_friction(0.02))
        elif fault == "arm_stop" and stage == "approach":
            world.schedule_protective_stop("left", world.time + 0.5)

    return on_stage


def make_grasp_source(setup: DryRunSetup, scene: SimScene) -> GraspSource:
    """The grasp source of `setup`, filtering with the run's planner options."""
    from cell.grasp_sources import (
        GRASP_SOURCES,
        ModelGraspSource,
        analytic_source_for,
        model_checkpoint_available,
        oracle_source_for,
    )

    source = setup.grasp_source
    if callable(source):
        return source
    if source == "auto":
        source = "model" if model_checkpoint_available(setup.checkpoint) else "analytic"
    options = setup.planner()
    if source == "model":
        return ModelGraspSource(setup.checkpoint, cell=scene.cell.config, planner_options=options)
    if source == "analytic":  # the cloud alone: nothing of the scene's truth
        return analytic_source_for(scene.cell.config, setup.seed, options)
    if source == "oracle":
        return oracle_source_for(scene.obj, scene.world.object_pose(), scene.cell.config, setup.seed, options)
    raise RoutineError(f"grasp source {source!r} does not exist. Available: {['auto', *GRASP_SOURCES]}")


def resolved_source_name(setup: DryRunSetup) -> str:
    from cell.grasp_sources import model_checkpoint_available

    if callable(setup.grasp_source):
        return getattr(setup.grasp_source, "__name__", type(setup.grasp_source).__name__)
    if setup.grasp_source == "auto":
        return "model" if model_checkpoint_available(setup.checkpoint) else "analytic"
    return str(setup.grasp_source)


def dry_run(
    setup: DryRunSetup = DryRunSetup(),
    scene: SimScene | None = None,
    on_stage: Callable[[str], None] | None = None,
) -> tuple[Report, SimScene]:
    """Run the routine once in simulation; returns the report and the scene it ran in.

    `on_stage` is called with each stage's name as it starts (progress display).
    """
    from cell.backends.sim import sim_bimanual_cell
    from cell.pick_lift import PickLiftRoutine, default_planner

    scene = build_scene(setup.object, setup.seed) if scene is None else scene
    world = scene.world
    hardware = sim_bimanual_cell(world, camera_noise=setup.camera_noise, seed=setup.seed)
    source = make_grasp_source(setup, scene)
    planner = default_planner(setup.planner())
    inject = fault_injector(world, setup.fault)

    def stage_started(stage: str) -> None:
        inject(stage)
        if on_stage is not None:
            on_stage(stage)

    routine = PickLiftRoutine(
        hardware,
        scene.cell,
        source,
        options=setup.options,
        planner=planner,
        lift_probe=world.object_lift,
        on_stage=stage_started,
        clock=lambda: world.time,
    )
    with hardware:
        report = routine.run()
    events = report.events + tuple(f"t = {t:.2f} s: {what}" for t, what in world.events)
    return replace(report, events=events), scene
