"""Decisions beyond the paper: calibrated belief over time, cost-aware actions, and a
value-of-information gate (paper appendix "Caveats and Limitations: POMDP Soundness").

Per person, the engine keeps a :class:`BeliefFilter` and calls, each step::

    if gate.should_call(filt.p_interact, preamble_or_none, t_s):
        result = reasoner(...)                      # Stage II
        filt.update(calibrator.calibrate([result.p_interact])[0], t_s)
    else:
        filt.predict(t_s, last_action)
    choice = policy.decide(filt.p_interact, result_or_none)   # -> Choice(action, why)

Policies come from :data:`POLICIES` (prompt, threshold, pomdp), gates from :data:`GATES`
(preamble, voi, both), calibrators from :data:`CALIBRATORS` (identity, temperature,
platt, isotonic). :class:`DecisionLayer` runs them per person for the engine and the
replay of ``eval policies``; :func:`fit_decision_model` fits a :class:`DecisionModel` on
person streams (``readtheroom train decisions``). See docs/decisions.md.
"""

from readtheroom.decisions.belief import BayesBridge, BeliefFilter, TransitionModel
from readtheroom.decisions.calibration import (
    CALIBRATORS,
    CalibrationChoice,
    IdentityCalibrator,
    IsotonicCalibrator,
    PlattCalibrator,
    TemperatureCalibrator,
    brier_score,
    choose_calibrator,
    expected_calibration_error,
    reliability_diagram,
)
from readtheroom.decisions.calibration_uncertainty import (
    EceFloor,
    HeldOutCalibration,
    ece_floor,
    leave_one_group_out,
)
from readtheroom.decisions.costs import ACTIONS, Costs
from readtheroom.decisions.fit import Fitted, fit_decision_model
from readtheroom.decisions.layer import DecisionLayer, load_decision_model
from readtheroom.decisions.model import DecisionModel
from readtheroom.decisions.policies import (
    POLICIES,
    Choice,
    Policy,
    PomdpPolicy,
    PromptPolicy,
    ThresholdPolicy,
)
from readtheroom.decisions.pomdp import PomdpSolution, solve_pomdp
from readtheroom.decisions.sensor import SensorModel
from readtheroom.decisions.streams import ClipAnswer, PersonStream, Tick
from readtheroom.decisions.voi import (
    GATES,
    BothGate,
    Gate,
    PreambleGate,
    VoiGate,
    expected_value_of_information,
)

__all__ = [
    "ACTIONS",
    "CALIBRATORS",
    "GATES",
    "POLICIES",
    "BayesBridge",
    "BeliefFilter",
    "BothGate",
    "CalibrationChoice",
    "Choice",
    "ClipAnswer",
    "Costs",
    "DecisionLayer",
    "DecisionModel",
    "EceFloor",
    "Fitted",
    "Gate",
    "HeldOutCalibration",
    "IdentityCalibrator",
    "IsotonicCalibrator",
    "PersonStream",
    "PlattCalibrator",
    "Policy",
    "PomdpPolicy",
    "PomdpSolution",
    "PreambleGate",
    "PromptPolicy",
    "SensorModel",
    "TemperatureCalibrator",
    "ThresholdPolicy",
    "Tick",
    "TransitionModel",
    "VoiGate",
    "brier_score",
    "choose_calibrator",
    "ece_floor",
    "expected_calibration_error",
    "expected_value_of_information",
    "fit_decision_model",
    "leave_one_group_out",
    "load_decision_model",
    "reliability_diagram",
    "solve_pomdp",
]
