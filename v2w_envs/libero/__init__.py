"""LIBERO on robosuite + MuJoCo, with the paper's task ids and regimes."""
