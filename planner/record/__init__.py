"""The assembly record: scan fit, plan and the signed-off record of one assembly (SPEC §9).

Public API::

    assemble(inner_path, outer_path, out_dir, *, identification=, scan=, plan_options=, profile=)
        -> AssemblyResult

It sits at the end of the data flow (files → clouds → fits → pose → plan → verdict → record): it imports
metrology and the planner, and only ``cli.py`` imports it.
"""

from planner.record.assemble import AssemblyResult, assemble
from planner.record.document import Identification
from planner.record.pipeline import PlanOptions, ScanOptions

__all__ = ["AssemblyResult", "Identification", "PlanOptions", "ScanOptions", "assemble"]
