"""One LIBERO env step with LIBERO's physics, bit for bit, and less MuJoCo work per substep.

robosuite's step runs, for each of its 25 substeps: ``mj_forward`` (the kinematics
the controller reads), the controller (whose ``update()`` calls ``mj_forward`` again
on the very same state), then ``mj_step``, which starts with a third ``mj_forward``
of that state. The position and velocity stages of the second and third passes
(kinematics, collision detection, the mass matrix) are pure functions of the
unchanged ``qpos``/``qvel``, so they are skipped here:

- the controller's ``forward()`` becomes ``mj_forwardSkip(..., mjSTAGE_VEL)``;
- ``mj_step`` becomes ``mj_step2`` (actuation, acceleration, constraint solve, Euler step).

The three constraint solves stay: each warm-starts from the one before, so a
skipped solve changes the last bits of ``qacc`` (measured: 1e-16 in ``qpos`` after
60 steps). Everything else (controller, gripper, observables, BDDL object states,
the success check) is robosuite's and LIBERO's own code, called in their order.
``tests/test_libero_physics.py`` compares ``qpos``/``qvel`` after 100 steps with
LIBERO's own ``ControlEnv``, bit for bit, in a separate process.
"""

from __future__ import annotations

import contextlib

import mujoco
import numpy as np


@contextlib.contextmanager
def kinematics_current(sim):
    """While the controller runs, its ``sim.forward()`` redoes only the stages after velocity."""
    model, data = sim.model._model, sim.data._data

    def forward_from_velocity_stage():
        mujoco.mj_forwardSkip(model, data, mujoco.mjtStage.mjSTAGE_VEL, 0)

    sim.forward = forward_from_velocity_stage  # an instance attribute shadows the method
    try:
        yield
    finally:
        del sim.forward


def applies_to(domain) -> bool:
    """True when ``domain`` steps with LIBERO's ``BDDLBaseDomain.step`` and robosuite's ``MjSim`` (what
    :func:`step` reproduces); a subclass that overrides either (a benchmark's own domain) keeps its own."""
    from libero.libero.envs.bddl_base_domain import BDDLBaseDomain
    from robosuite.environments.base import MujocoEnv
    from robosuite.utils.binding_utils import MjSim

    cls = type(domain)
    return (cls.step is BDDLBaseDomain.step and cls._update_observables is MujocoEnv._update_observables
            and type(domain.sim).forward is MjSim.forward and type(domain.sim).step is MjSim.step)


# The sections of a LIBERO env step, as (piece, the domain env's method that runs it): robosuite's and LIBERO's
# own methods, which :func:`step` calls in this order. Named here, beside the code that calls them, so a
# profiler (benchmarks/env_step.py) times them through :func:`step_sections` without naming private methods.
STEP_SECTIONS = (
    ("controller (OSC + gripper, Python)", "_pre_action"),
    ("observables (robosuite, Python)", "_update_observables"),
    ("observables (robosuite, Python)", "_get_observations"),
    ("object states + success (LIBERO)", "_post_action"),
    ("object states + success (LIBERO)", "_check_success"),
)


def step_sections(domain) -> list[tuple[str, object, str]]:
    """``(piece, owner, method name)`` of each section of ``domain``'s step (``LiberoEnv.raw_env``): a
    profiler wraps ``getattr(owner, method)`` under ``piece`` to time it, in robosuite's step and in ours."""
    return [(piece, domain, method) for piece, method in STEP_SECTIONS]


def step(domain, action) -> tuple[dict, float, bool, dict]:
    """``domain.step(action)`` for a LIBERO ``BDDLBaseDomain`` (robosuite ``MujocoEnv``), same results.

    Returns robosuite's ``(observations, reward, done, info)``, with ``done`` LIBERO's success.
    """
    if domain.done:
        raise ValueError("executing action in terminated episode")
    if domain.action_dim == 4 and len(action) > 4:  # LIBERO's OSC_POSITION form of a 7-D action
        action = np.concatenate((action[:3], action[-1:]), axis=-1)
    sim = domain.sim
    model, data = sim.model._model, sim.data._data
    domain.timestep += 1
    for substep in range(int(domain.control_timestep / domain.model_timestep)):
        mujoco.mj_forward(model, data)
        with kinematics_current(sim):
            domain._pre_action(action, substep == 0)
        mujoco.mj_step2(model, data)  # mj_step less its first half, which the forward above computed
        domain._update_observables()
    domain.cur_time += domain.control_timestep  # once per step, as robosuite adds it
    reward, _, info = domain._post_action(action)
    observations = domain._get_observations()
    return observations, reward, bool(domain._check_success()), info
