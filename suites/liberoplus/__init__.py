"""Data only: the LIBERO-Plus variant catalog (``catalog.yaml``) and its contact sheet.

A package so that installs ship the catalog with the code (see ``v2w_envs.liberoplus.catalog``).
"""
