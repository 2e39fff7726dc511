"""Training pipeline of the method: IDM, video teacher, distillation buffer, student.

Import the stage functions from :mod:`v2w_policies.training.pipeline`; the CLI is
:mod:`v2w_cli.train`. Nothing here imports the simulator.
"""
