"""bess_agent: write a bess-hil battery agent in Python.

Subclass :class:`Agent`, implement :meth:`Agent.step`, and run it; ``bess-hil run``
starts the program for a battery (``[[battery]] agent = { program = "python3",
args = ["my_agent.py"] }`` or ``--agent-program 2="python3 my_agent.py"``). The base
class does everything agent/CONTRACT.md asks besides the step: the run's iceoryx2
namespace and QoS (from the contract file the launcher writes), the start-up
announcement, one setpoint per measurement in order, the wake-ups, the exit codes.
"""

from .agent import Agent, Measurement, Setpoint
from .layouts import (
    AgentEventMsg,
    AppliedRef,
    EdgeMsg,
    Header,
    MeasurementMsg,
    SetpointMsg,
    TelemetryMsg,
)

__all__ = [
    "Agent",
    "Measurement",
    "Setpoint",
    "Header",
    "MeasurementMsg",
    "SetpointMsg",
    "EdgeMsg",
    "AgentEventMsg",
    "AppliedRef",
    "TelemetryMsg",
]
