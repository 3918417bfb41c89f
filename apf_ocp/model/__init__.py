"""The one compiled model and what turns it into numbers: :func:`compile_model` (a
Scenario's CasADi Functions, true and planner), the discrete models (RK4, the thesis's
closed-form step) and the multiple-shooting transcription that builds every NLP (the
minimum-time OCP's and the receding-horizon one's).

Imports the foundation, ``world`` and ``scenario``.
"""
from .model import RK4_SUBSTEPS, Model, compile_model, ground_frame

__all__ = ["Model", "compile_model", "ground_frame", "RK4_SUBSTEPS"]
