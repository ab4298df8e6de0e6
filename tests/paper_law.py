"""Controller settings for the tests of the law: the paper's own law (Euler update, no
e-modification, projection, freeze or buoyancy estimate) with chosen changes, as a validated
`ControllerConfig` and as the `LawSettings` derived from it."""

from __future__ import annotations

import math

from sqs_cosim.controller.config import ControllerConfig
from sqs_cosim.controller.law import LawSettings, law_settings

PAPER_LAW = {"adaptation_update": "euler", "e_modification": 0.0, "theta_bound_factor": math.inf,
             "freeze_adaptation_on_saturation": False, "restoring_adaptation": False}


def paper_config(**changes) -> ControllerConfig:
    return ControllerConfig(**{**PAPER_LAW, **changes})


def paper_settings(design, nominal, **changes) -> LawSettings:
    """The law's constants of the paper's law with `changes` (keys of ControllerConfig)."""
    return law_settings(paper_config(**changes), design.gamma, nominal)
