"""Every tunable of the pick-lift planner, as one frozen value."""

from __future__ import annotations

from dataclasses import dataclass

from planning.errors import PlanningError

PLANNERS = ("RRTConnect", "RRT", "BKPIECE1", "KPIECE1", "PRM")
CARTESIAN_SOLVERS = ("analytic", "mink")


@dataclass(frozen=True)
class PlannerOptions:
    """Options of `plan_pick_lift`, and the one set of constants of the deployability
    filter (`planning.deployability`) that the search and every grasp source apply.

    Distances [m], times [s], forces [N], angles [rad].

    The filter's rules, per grasp (and arm) unless said otherwise:
    - reach: the tool flange, `FLANGE_TO_BASE` behind the grasp origin along its approach
      axis, within `shoulder_reach` of the arm's shoulder joint (the base frame raised by
      the UR5e's first DH offset);
    - approach: a grasp whose approach axis has a world z component above
      `max_approach_z` comes from below;
    - table: the lowest corner of the gripper's collision boxes, at the grasp (its width)
      and at the pre-grasp (its opening), at least `table_clearance` above the table top;
    - fingers: at least `min_points_between_fingers` cloud points inside the closing
      region (the volume the pads sweep from the grasp's width), grown by
      `finger_region_margin` on every side (0 points: rule off);
    - palm: the gripper's palm box at the grasp and along the approach from the
      pre-grasp clear of the object's `voxel_size` boxes (the collision world's object);
    - per pair: the two grippers at their grasps (and widths) do not overlap.
    """

    pregrasp_offset: float = 0.10  # back along each grasp's approach axis
    lift_height: float = 0.15  # the rise, both TCPs together (straight up where the arms can follow it)
    # A lift the arms cannot follow that far (a tall object near the top of their reach)
    # stops lower, in steps of 2 cm, but not below this: a lift of 8 cm still clears the
    # table and shows the grasp holds. Equal to lift_height: all or nothing.
    min_lift_height: float = 0.08
    # Where no straight-up lift can be followed (the line leaves the reach or crosses a
    # singularity: a tall object far from the arms), the lift leans towards the arms'
    # bases by these angles from the vertical, each tried at every height, in order.
    # (0.0,): straight up only.
    lift_tilts: tuple[float, ...] = (0.0, 0.5236, 0.7854)  # 0, 30, 45 deg
    hold_time: float = 0.5
    open_margin: float = 0.02  # opening beyond the grasp width during approach (clamped to the stroke)
    grip_force: float = 60.0
    gripper_speed: float = 0.1  # [m/s] closing/opening speed, sets the close/open durations
    cartesian_step: float = 0.005  # waypoint spacing of straight-line segments
    max_tcp_step: float = 0.01  # dense-validation resolution along any path
    voxel_size: float = 0.025  # object cloud -> FCL boxes
    table_clearance: float = 0.005  # lowest gripper box corner (grasp and pre-grasp) above the table top
    shoulder_reach: float = 0.95  # shoulder joint to the tool flange behind the grasp
    max_approach_z: float = 0.5  # world z of the approach axis above which a grasp comes from below
    min_points_between_fingers: int = 3  # cloud points a closing region must hold (0: rule off)
    finger_region_margin: float = 0.01  # the closing region grown on every side: the cloud is sparse and noisy
    planner: str = "RRTConnect"
    planning_time: float = 1.0  # OMPL budget per call
    time_budget: float = 10.0  # the whole search: no OMPL run starts, no new pair is tried after it
    seed: int = 0
    velocity_scale: float = 1.0  # share of the UR5e joint limits to use
    sample_rate: float = 125.0  # [Hz]
    cartesian_solver: str = "analytic"  # of the coordinated lift: "analytic" or "mink" (see planning.cartesian)
    max_pairs: int | None = None  # only try the best N pairs
    ik_branches_per_arm: int = 4  # nearest collision-free IK solutions per arm tried at each grasp (of up to 16)
    plan_home: bool = True  # plan the final return to the start configuration

    def __post_init__(self) -> None:
        if self.planner not in PLANNERS:
            raise PlanningError(f"planner {self.planner!r} is not supported. Available planners: {list(PLANNERS)}")
        if self.cartesian_solver not in CARTESIAN_SOLVERS:
            raise PlanningError(
                f"cartesian_solver {self.cartesian_solver!r} is not supported. Available: {list(CARTESIAN_SOLVERS)}"
            )
        for name in (
            "pregrasp_offset",
            "lift_height",
            "cartesian_step",
            "max_tcp_step",
            "voxel_size",
            "planning_time",
            "time_budget",
            "sample_rate",
            "gripper_speed",
        ):
            value = getattr(self, name)
            if not value > 0:
                raise PlanningError(f"PlannerOptions.{name} must be > 0, got {value!r}")
        if not 0 < self.min_lift_height <= self.lift_height:
            raise PlanningError(
                f"PlannerOptions.min_lift_height must be in (0, lift_height = {self.lift_height!r}], "
                f"got {self.min_lift_height!r}"
            )
        if not self.lift_tilts or not all(0.0 <= t < 1.3 for t in self.lift_tilts):
            raise PlanningError(
                f"PlannerOptions.lift_tilts must be angles from the vertical in [0, 1.3) rad, got {self.lift_tilts!r}"
            )
        if not -1.0 <= self.max_approach_z <= 1.0:
            raise PlanningError(
                f"PlannerOptions.max_approach_z is a direction's z component in [-1, 1], got {self.max_approach_z!r}"
            )
        if self.min_points_between_fingers < 0 or self.finger_region_margin < 0 or self.shoulder_reach <= 0:
            raise PlanningError(
                "PlannerOptions.min_points_between_fingers and finger_region_margin must be >= 0 and shoulder_reach > 0, "
                f"got {self.min_points_between_fingers!r}, {self.finger_region_margin!r}, {self.shoulder_reach!r}"
            )
        if not 0 < self.velocity_scale <= 1:
            raise PlanningError(f"PlannerOptions.velocity_scale must be in (0, 1], got {self.velocity_scale!r}")
