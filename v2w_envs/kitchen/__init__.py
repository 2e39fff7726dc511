"""FrankaKitchen envs (``Vid2WAM/KitchenLowData-v0``, ``Vid2WAM/KitchenNovel-v0``).

Importing this package imports neither Gymnasium-Robotics nor MuJoCo; ``tasks`` is pure data.
"""
