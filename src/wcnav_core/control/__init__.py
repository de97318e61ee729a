"""Control: the step contract, the proposers' common types and the safety gate (the one door to the wheels)."""

from .contract import Controller, StepInfo, StepResult, StepStatus
from .gate import GateDecision, GateScene, Proposal, SafetyGate

__all__ = ["Controller", "GateDecision", "GateScene", "Proposal", "SafetyGate", "StepInfo", "StepResult", "StepStatus"]
