"""Step analysis: what each drive cycle did to the rotor."""

from labrig.analysis.steps import CycleResult, StepSummary, analyse_cycles

__all__ = ["CycleResult", "StepSummary", "analyse_cycles"]
