"""Our envs in other harnesses: :mod:`v2w_envs.interop.vla_eval` (a vla-eval benchmark class) and the
observation layouts of openpi's and vla-eval's wire formats (:mod:`v2w_envs.interop.observations`)."""
