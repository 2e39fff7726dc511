"""``Vid2WAM/LiberoPlus-v0``: a LIBERO task under one LIBERO-Plus perturbation variant.

The official LIBERO-Plus assets cannot be fetched here, so every factor is
generated procedurally on the real LIBERO scenes. A variant is an index into
the stored catalog (``v2w_envs/liberoplus/catalog.yaml``) of its suite and factor;
its record fixes a seed and a strength level, so ``(suite, factor, variant)``
determines the perturbation on every machine. The perturbation applies to
whichever ``task_id`` is asked for; the catalog also names the task and init
state (``task.extra["catalog_task_id"]``, ``["catalog_trial"]``) each variant is
evaluated on in the paper's protocol (500 variants per suite).

## Factors
| factor | what changes | where |
|---|---|---|
| ``camera`` | agentview pose (orbit, elevation, distance, roll) and field of view | model, once |
| ``robot`` | initial arm joint configuration (collision-free, reachable) | every reset |
| ``language`` | ``instruction`` replaced by a reviewed rewrite | construction |
| ``light`` | light intensity, colour, direction, shadows, ambient | model, once |
| ``background`` | table, floor and wall textures | model, once |
| ``noise`` | Gaussian noise, blur, JPEG, exposure on both camera images | every image |
| ``layout`` | target displaced, 1-3 library objects added | scene build + every reset |

Each factor module documents its ranges as a function of the strength level.

## Arguments
Those of :class:`~v2w_envs.libero.env.LiberoEnv`, plus

| arg | default | |
|---|---|---|
| ``factor`` | required | ``camera|robot|language|light|background|noise|layout`` |
| ``variant`` | required | index into the suite's catalog for that factor (0-71 or 0-70) |
| ``regime`` | ``"novel"`` | ``low-data`` or ``novel`` |
| ``split`` | ``"8/9"`` | the novel split; accepted and ignored in the low-data regime |

``task.extra`` and every ``info`` carry ``factor``, ``variant`` and ``strength``
so recorded episodes give the per-factor breakdown.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from v2w_envs import protocol
from v2w_envs.libero import tasks as libero_tasks
from v2w_envs.libero.env import LiberoEnv
from v2w_envs.liberoplus import background, camera, catalog, language, layout, light, noise, robot


class LiberoPlusEnv(LiberoEnv):
    def __init__(
        self,
        suite: str = "spatial",
        task_id: int = 0,
        split: str | None = None,
        regime: str = "novel",
        factor: str | None = None,
        variant: int | None = None,
        image_size: int = 224,
        render_mode: str | None = "rgb_array",
        step_protocol: str = protocol.DEFAULT_STEP_PROTOCOL,
        max_steps: int | None = None,
        render_quality: str = "libero",
    ):
        if factor is None:
            raise ValueError(f"factor is required. Valid factors: {', '.join(catalog.FACTORS)}.")
        catalog.check_factor(factor)
        if variant is None:
            n = len(catalog.variants(suite, factor))
            raise ValueError(f"variant is required. Valid variants: 0-{n - 1}.")
        record = catalog.lookup(suite, factor, variant)
        protocol.choose("regime", regime, protocol.REGIMES)
        if regime == "low-data":
            # Suites pass one split for both regimes; low-data withholds nothing, so it has no effect.
            if split is not None:
                protocol.check_split(split)
            split = None
        else:
            split = split or protocol.DEFAULT_SPLIT
        super().__init__(suite=suite, task_id=task_id, regime=regime, split=split, image_size=image_size,
                         render_mode=render_mode, step_protocol=step_protocol, max_steps=max_steps,
                         render_quality=render_quality)

        self.factor = factor
        self.variant = int(variant)
        self.variant_seed = int(record["seed"])  # fixes every random draw of the perturbation
        self.strength = float(record["strength"])
        self.original_instruction = self.instruction  # bookkeeping only: never shown to a policy
        self.perturbation: dict = {}  # what was applied (parameters, draws), for inspection
        if factor == "language":
            self.instruction, chosen = language.rewrite(self.suite, self.original_instruction, self.variant_seed,
                                                        self.strength)
            self.perturbation = chosen
        elif factor == "noise":
            self.perturbation = noise.parameters(self.variant_seed, self.strength)
        self._noise = self.perturbation if factor == "noise" else None
        self._distractors: list[tuple[str, str]] = []
        self._original_bddl = self.libero_task.bddl_file
        self._state_map = None
        self.task = dataclasses.replace(
            self.task,
            instruction=self.instruction,
            extra={"benchmark": "libero-plus", "factor": factor, "variant": self.variant,
                   "strength": self.strength, "seed": self.variant_seed,
                   "catalog_task_id": int(record["task_id"]), "catalog_trial": int(record["trial"])},
        )

    # ------------------------------------------------------------------ hooks
    def _make_sim(self):
        if self.factor == "layout":
            # Distractors must exist in the MJCF, so they go into a patched BDDL before LIBERO builds the scene.
            # From the original file every time: close() then reset() rebuilds the same scene.
            with open(self._original_bddl) as f:
                text = f.read()
            self._distractors = layout.choose_distractors(text, self.variant_seed, self.strength)
            patched = layout.patched_bddl(self._original_bddl, self._distractors)
            self.libero_task = dataclasses.replace(self.libero_task, bddl_file=patched)
        super()._make_sim()
        if self.factor == "layout":
            env = self.raw_env.env
            joints = [env.objects_dict[name].joints[-1] for name, _ in self._distractors]
            self._state_map = layout.StateMap(self.model, joints)

    def _configure_model(self, model) -> None:
        super()._configure_model(model)
        # Runs once per simulator (hard_reset=False keeps the model), before the renderer exists.
        if self.factor == "camera":
            self.perturbation = camera.apply(model, self.data, self.variant_seed, self.strength)
        elif self.factor == "light":
            self.perturbation = light.apply(model, self.variant_seed, self.strength)
        elif self.factor == "background":
            self.perturbation = background.apply(model, self.variant_seed, self.strength)

    def _apply_init_state(self, trial: int) -> None:
        if self.factor == "layout":
            state = libero_tasks.init_states(self.suite, self.task_id)[trial]
            self._env.set_init_state(self._state_map.expand(state, self.data.qpos))
            self.perturbation = layout.arrange(
                self.raw_env.env, self._distractors, self.variant_seed, self.strength, trial
            )
            self._regenerate_obs()
        elif self.factor == "robot":
            super()._apply_init_state(trial)
            self.perturbation = robot.apply(self.raw_env.env, self.variant_seed, self.strength, trial)
            self._regenerate_obs()
        else:
            super()._apply_init_state(trial)

    def _regenerate_obs(self) -> None:
        self.raw_obs = self._env.regenerate_obs_from_state(self.sim.get_state().flatten())

    def _postprocess_image(self, camera_name: str, image: np.ndarray, step: int) -> np.ndarray:
        if self._noise is None:
            return image
        return noise.apply(image, self._noise, self.variant_seed, camera_name, step)

    def _info(self, success: bool) -> dict:
        info = super()._info(success)
        info.update(factor=self.factor, variant=self.variant, strength=self.strength)
        return info
