"""Scenario files shipped with apf-ocp (thesis cases and examples)."""
