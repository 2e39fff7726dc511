"""Evaluation protocols as data (YAML) and the code that runs them."""
