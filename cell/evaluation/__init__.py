"""The grasp benchmark behind `cell eval`: methods x objects x conditions in simulated trials.

What every method gets, and how it is judged, is the same for all:

- one observed cloud per object (`observation`): the object resting on the table at a
  seeded pose, seen by both simulated Kinects and registered by the cell's perception;
  only the `oracle` (privileged, marked so in the table and the JSON) also reads the
  true mesh and centre of mass;
- the same number of ranked pairs asked of every method (512 by default); the buckets
  (top 1%, 30%, 50%) are cut from that number, and a rank a method did not fill counts
  as a failed trial (`ranks`);
- trials with the object on the table (`sim_cell.grasp_trial`): a gripper in the table
  fails, and the table never holds the object up; in the disturbance condition the cube
  is aimed at the object's top surface and its hit rate is reported.

Scored as the paper does (`scoring`): success of the top 1/30/50 %, diversity of the
successful pairs among the top 30/50 % (`sim_cell.diversity`, on the tried pairs only:
a lower bound under rank sampling, the same budget for every method), and the seconds
a method took to propose its pairs. One JSON line per (object, method, condition) goes
to an optional JSONL file that a later run resumes from (`records`).

The rooms: `ranks` (which ranks are tried, the rates they estimate), `records` (the
record and its file), `summary` (means and the markdown table), `objects` (`--objects`),
`observation` (the observed cloud), `methods` (the adapters), `scoring`, `run` (the
orchestration, `evaluate`).
"""

from cell.evaluation.methods import METHODS, NETWORK_METHODS, MethodContext, MethodUnavailable, build_methods
from cell.evaluation.objects import MESH_SUFFIXES, TEST_SEED_OFFSET, resolve_objects
from cell.evaluation.observation import ObservedCloud, observe
from cell.evaluation.ranks import (
    DEFAULT_MAX_TRIALS,
    TOP_DIVERSITY,
    TOP_SUCCESS,
    bucket_size,
    sample_ranks,
    strata,
    success_rates,
)
from cell.evaluation.records import EvalRecord, append_record, read_records
from cell.evaluation.run import EVAL_PARAMS, PROTOCOL, EvalSettings, RunCost, evaluate, object_seed
from cell.evaluation.scoring import MISSING_RANK, Score, score
from cell.evaluation.summary import PRIVILEGED_MARK, MethodSummary, cube_hit_rate, markdown_table, summarize

__all__ = [
    "DEFAULT_MAX_TRIALS",
    "EVAL_PARAMS",
    "MESH_SUFFIXES",
    "METHODS",
    "MISSING_RANK",
    "NETWORK_METHODS",
    "PRIVILEGED_MARK",
    "PROTOCOL",
    "TEST_SEED_OFFSET",
    "TOP_DIVERSITY",
    "TOP_SUCCESS",
    "EvalRecord",
    "EvalSettings",
    "MethodContext",
    "MethodSummary",
    "MethodUnavailable",
    "ObservedCloud",
    "RunCost",
    "Score",
    "append_record",
    "bucket_size",
    "build_methods",
    "cube_hit_rate",
    "evaluate",
    "markdown_table",
    "object_seed",
    "observe",
    "read_records",
    "resolve_objects",
    "sample_ranks",
    "score",
    "strata",
    "success_rates",
    "summarize",
]
