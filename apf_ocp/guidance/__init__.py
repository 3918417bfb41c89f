"""Guidance laws: each is a callable ``law(t, x) -> u`` built from a compiled Model (the APF, the
continuous-control law, the RH-APF hybrid with its RH update, terminal costs and end game), and
the APF rollout as a guess for an NLP.

Imports the foundation, ``world``, ``zermelo``, ``model`` and ``sim``; never ``ocp``
(the OCP seeds from the APF rollout, so it sits above).
"""
