"""``v2w train idm|teacher|student`` and ``v2w distill``.

Every command reads demonstrations through the regime-aware builder
(``--data --benchmark --suite --regime --split``), so each stage only sees what
the paper lets it see, and runs unchanged under ``torchrun`` (one process per
device; gloo on CPU)::

    v2w train idm     --data demos/ --benchmark libero --suite spatial --regime low-data --out runs/idm
    v2w train teacher --data demos/ ... --out runs/teacher
    v2w distill       --data demos/ ... --teacher runs/teacher --idm runs/idm --out runs/buffer
    v2w train student --data demos/ ... --variant vid2wam --pseudo runs/buffer --out runs/vid2wam
    v2w train student --data demos/ ... --variant fastwam --out runs/fastwam
    torchrun --nproc_per_node 2 -m v2w_cli train idm ...

``--config tiny|tiny-idm|play-idm|broad-play-idm|libero-idm|paper|PATH`` picks the sizes,
``--set key.sub=value`` overrides entries, ``--weights-root DIR`` points the paper config at local Wan checkpoints; an
interrupted run resumes from ``OUT/checkpoint-last`` (``--no-resume`` starts over).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from v2w_envs.benchmark import benchmark_names
from v2w_policies.configs import BUNDLED
from v2w_policies.training.variants import VARIANTS


def _common(p: argparse.ArgumentParser, data_required: bool = True) -> None:
    p.add_argument("--data", required=data_required, nargs="+", help="HDF5 demonstration file(s) or folder")
    p.add_argument("--benchmark", default="libero", choices=benchmark_names(records_demos=True),
                   help="which benchmark's demos (default libero)")
    p.add_argument(
        "--suite", default="spatial", help="benchmark suite: spatial, object, goal or long (LIBERO); mt50 (Meta-World)"
    )
    p.add_argument("--regime", default="low-data", choices=["low-data", "novel"],
                   help="low-data (every task, few demos) or novel (withheld tasks have no demos); default low-data")
    p.add_argument("--split", default=None,
                   help="novel-task split: 0/1, 3/6 or 8/9 (LIBERO); ml45, ml10, siblings or very-hard (Meta-World)")
    p.add_argument("--tasks", default=None, help="restrict to these paper task ids, e.g. 0,1,2 (default: the suite)")
    p.add_argument("--demos-per-task", type=int, default=None, help="demo budget per seen task (default: the regime's)")
    p.add_argument("--allow-fewer", action="store_true", help="accept tasks with fewer demos than the budget")
    p.add_argument("--config", default="tiny", help=f"bundled config ({', '.join(BUNDLED)}; default tiny) or a "
                                                    "YAML path")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config entry, e.g. student.train.steps=50 (repeatable)")
    p.add_argument("--weights-root", default=None,
                   help="folder with Wan2.2-TI2V-5B-Diffusers/ and Wan2.1-I2V-14B-Diffusers/: fills the config's "
                        "weight paths (paper scale)")
    p.add_argument("--out", required=True, help="output folder (checkpoints, final model)")
    p.add_argument("--device", default=None, help="cpu, cuda or cuda:N (default: the config's)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: the config's)")
    p.add_argument("--no-resume", dest="resume", action="store_false", help="ignore OUT/checkpoint-last")
    p.add_argument("--stop-after", type=int, default=None, help=argparse.SUPPRESS)  # simulate an interruption


def _setup(args):
    from v2w_policies.configs import apply_overrides, load_config
    from v2w_policies.training.common import init_distributed

    cfg = load_config(args.config)
    if getattr(args, "weights_root", None):
        from v2w_policies.training.paper_path import point_at_weights

        point_at_weights(cfg, args.weights_root)
    cfg = apply_overrides(cfg, args.overrides)
    if args.seed is not None:
        cfg["seed"] = args.seed
    env = init_distributed(args.device or cfg.get("device", "cpu"))
    args.lazy = bool(cfg.get("data", {}).get("stream", False))  # stream frames from the files
    return cfg, env


def _selection(args) -> dict:
    """The demonstrations a stage reads: ``regime_dataset``/``load_trajectories`` keyword arguments."""
    data = args.data[0] if args.data and len(args.data) == 1 else args.data
    return dict(data=data, benchmark=args.benchmark, suite=args.suite, regime=args.regime, split=args.split,
                tasks=args.tasks, demos_per_task=args.demos_per_task, allow_fewer=args.allow_fewer,
                lazy=getattr(args, "lazy", False))


def _report(env, res: dict, extra: dict | None = None) -> int:
    if env.is_main:
        summary = {"step": res.get("step"), "finished": res.get("finished"), "first_tenth": res.get("first_tenth"),
                   "last_tenth": res.get("last_tenth"), **(extra or {})}
        print(json.dumps(summary, indent=2, default=str))
    return 0


def cmd_train_idm(args) -> int:
    from v2w_policies.training.data import load_trajectories
    from v2w_policies.training.pipeline import train_idm
    from v2w_policies.training.play import idm_play

    cfg, env = _setup(args)
    eps = load_trajectories("idm", **_selection(args))
    play = idm_play(cfg, _selection(args), eps, log=print if env.is_main else None, cache=args.play_cache)
    targets = ["action", "state"] if args.target == "both" else [args.target]
    out = {}
    for t in targets:
        res = train_idm(eps, cfg, args.out, t, env, resume=args.resume, stop_after=args.stop_after, play=play)
        out[t] = res["best"]
    if env.is_main:
        print(json.dumps({"best": out}, indent=2, default=str))
    return 0


def cmd_train_teacher(args) -> int:
    snapshots = _step_list(args.snapshots) if args.snapshots else ()  # a bad list fails before any work
    from v2w_policies.training.data import load_trajectories
    from v2w_policies.training.pipeline import train_teacher

    from v2w_policies.training.data import regime_dataset

    cfg, env = _setup(args)
    selection = _selection(args)
    dataset = regime_dataset(**selection)
    if args.pretrain:
        # Task-agnostic pretraining: every task with demos in --data that the regime does not withhold
        # (the builder refuses withheld ones), all of their demos.
        if args.tasks:
            raise ValueError("--pretrain trains on every task in --data that the regime does not withhold; "
                             "drop --tasks")
        tasks = dataset.tasks_with_demos()
        if not tasks:
            raise ValueError(f"--pretrain: no demos of a task the regime does not withhold in {args.data}")
        selection.update(tasks=tasks, allow_fewer=True)
        if env.is_main:
            print(f"[teacher/pretrain] {len(tasks)} tasks of {args.benchmark}/{dataset.suite}: "
                  f"{','.join(map(str, tasks))}", flush=True)
    withheld = (args.benchmark, dataset.suite, dataset.regime.novel_task_ids)
    res = train_teacher(load_trajectories("teacher", **selection), cfg, args.out, env, resume=args.resume,
                        stop_after=args.stop_after, init_from=args.init_from, withheld=withheld,
                        snapshot_steps=snapshots)
    return _report(env, res, {"model": f"{args.out}/model"})


def cmd_train_student(args) -> int:
    from v2w_policies.training.buffer import PseudoBuffer
    from v2w_policies.training.data import load_trajectories
    from v2w_policies.training.pipeline import check_variant, train_student

    cfg, env = _setup(args)
    v = check_variant(args.variant)
    records = None
    if v["pseudo"]:
        if not args.pseudo:
            raise ValueError(f"variant {args.variant!r} needs --pseudo BUFFER_DIR (from `v2w distill`)")
        records = PseudoBuffer(args.pseudo).load_all()
    res = train_student(load_trajectories("student", **_selection(args)), records, cfg, args.out, args.variant, env,
                        resume=args.resume, stop_after=args.stop_after)
    res.pop("model", None)
    res.pop("history", None)
    return _report(env, res, {"model": f"{args.out}/model", "variant": args.variant})


def _step_list(text: str) -> tuple[int, ...]:
    """``--snapshots 100,300,1000`` -> (100, 300, 1000)."""
    try:
        steps = tuple(int(k) for k in text.split(",") if k.strip())
    except ValueError:
        raise ValueError(f"--snapshots: expected comma-separated step counts such as 100,300,1000, got {text!r}")
    if not steps or min(steps) < 1:
        raise ValueError(f"--snapshots: step counts must be positive integers, got {text!r}")
    return steps


def _source_teacher(buffer: str) -> str:
    """The teacher named by a buffer's own quality.json (distill writes it), else 'the teacher of BUFFER'."""
    path = Path(buffer) / "quality.json"
    if path.exists():
        return str(json.loads(path.read_text()).get("teacher", f"the teacher of {buffer}"))
    return f"the teacher of {buffer}"


def cmd_distill(args) -> int:
    from v2w_policies.training.data import regime_dataset
    from v2w_policies.training.pipeline import distill, load_idm
    from v2w_policies.training.teachers import make_teacher

    import importlib
    import os

    from v2w_policies.training.teachers import available_teachers

    if args.relabel_from:  # the same rollouts, labelled by another IDM: no teacher, no first frames
        from v2w_policies.training.pipeline import relabel

        if args.teacher or args.teacher_checkpoint:
            raise ValueError("--relabel-from reuses the buffer's teacher videos; leave out --teacher")
        cfg, env = _setup(args)
        gate, withheld = None, ()
        if args.quality_rollouts and env.is_main:  # the same gate as distill's, on the new labels
            from v2w_policies.training.data import load_trajectories
            from v2w_policies.training.quality import QualityGate

            gate = QualityGate(load_trajectories("student", **_selection(args)), max_rollouts=args.quality_rollouts)
            withheld = regime_dataset(**_selection(args)).withheld_task_ids
        res = relabel(args.relabel_from, load_idm(args.idm, "action", env.device),
                      load_idm(args.idm, "state", env.device), args.out, progress=env.is_main,
                      on_rollout=gate, withheld_task_ids=withheld)
        if env.is_main:
            print(json.dumps(res, indent=2))
            if gate is not None and gate.rows:
                print(gate.report(args.out, f"{_source_teacher(args.relabel_from)}, relabelled by {args.idm}"))
        return 0
    for mod in args.plugin or []:  # modules that register more teachers (oracle, degraded, ...)
        importlib.import_module(mod)
    spec, ckpt = args.teacher, args.teacher_checkpoint
    if args.teacher_kind:  # older spelling: --teacher-kind NAME [--teacher CHECKPOINT]
        spec, ckpt = args.teacher_kind, ckpt or args.teacher
    if not spec:
        raise ValueError("--teacher is required: a teacher checkpoint folder or a registered teacher "
                         f"({', '.join(available_teachers())})")
    if spec.split(":", 1)[0] not in available_teachers():
        if not os.path.exists(spec):
            raise ValueError(f"--teacher {spec!r} is neither a registered teacher ({', '.join(available_teachers())}) "
                             "nor an existing checkpoint folder")
        spec, ckpt = "learned", spec
    cfg, env = _setup(args)
    start = args.first_frame_trial_start
    if args.first_frame_trials:
        trials = range(start, start + args.first_frame_trials)
    elif start or args.seen_first_frames == "env":
        raise ValueError("--first-frame-trial-start / --seen-first-frames env need --first-frame-trials N")
    else:
        trials = None
    # "none" is the paper's novel regime: the withheld (target) tasks' first frames only.
    select = {"which": "withheld"} if args.seen_first_frames == "none" else {"seen_source": args.seen_first_frames}
    dataset = regime_dataset(**_selection(args))
    firsts = dataset.first_frames(trials=trials, image_size=args.first_frame_size, **select)
    if args.limit:
        firsts = firsts[: args.limit]
    if spec == "learned":
        from v2w_policies.training.lineage import read_trained_on, refuse_leak

        refuse_leak(read_trained_on(ckpt), args.benchmark, dataset.suite, dataset.regime.novel_task_ids,
                    what=f"teacher checkpoint {ckpt}")
    teacher = make_teacher(spec, checkpoint=ckpt, device=env.device, config=cfg)
    gate = None
    if args.quality_rollouts and env.is_main:
        from v2w_policies.training.data import load_trajectories
        from v2w_policies.training.quality import QualityGate

        gate = QualityGate(load_trajectories("student", **_selection(args)), max_rollouts=args.quality_rollouts)
    res = distill(firsts, teacher, load_idm(args.idm, "action", env.device), load_idm(args.idm, "state", env.device),
                  cfg, args.out, env, num_frames=args.num_frames, on_rollout=gate)
    if env.is_main:
        print(json.dumps(res, indent=2))
        if gate is not None and gate.rows:
            print(gate.report(args.out, spec))
    return 0


def cmd_plan(args) -> int:
    from v2w_policies.configs import apply_overrides, load_config
    from v2w_policies.training.memory_plan import format_plan, plan

    cfg = apply_overrides(load_config(args.config), args.overrides)
    stages = plan(cfg, args.gpus, args.gpu_mem, cpu_offload=args.cpu_offload, variant=args.variant)
    print(format_plan(stages, args.gpus, args.gpu_mem, cfg.get("name", args.config), args.cpu_offload))
    if not args.cpu_offload and any(s.largest_micro_batch(args.gpu_mem) < 1 for s in stages):
        print()
        stages = plan(cfg, args.gpus, args.gpu_mem, cpu_offload=True, variant=args.variant)
        print(format_plan(stages, args.gpus, args.gpu_mem, cfg.get("name", args.config), True))
        print("(set train.cpu_offload=true for the stages that do not fit without it)")
    return 0


def add_commands(subparsers) -> None:
    p = subparsers.add_parser(
        "plan", help="per-GPU memory of every stage and the largest micro-batch that fits",
        description="Per-GPU memory of every training stage (teacher, IDM, student) for a config, and the largest "
                    "micro-batch that fits; with --cpu-offload, the host RAM it needs. Computed, nothing is "
                    "trained: e.g. `v2w plan --config paper --gpus 8 --gpu-mem 80`.")
    p.add_argument("--config", default="tiny", help=f"bundled config ({', '.join(BUNDLED)}; default tiny, as every "
                                                    "command) or a YAML path")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key, e.g. student.train.batch_size=4 (repeatable)")
    p.add_argument("--gpus", type=int, default=8, help="GPUs the run is sharded over (default 8)")
    p.add_argument("--gpu-mem", type=float, default=80, help="memory of one GPU in GB (default 80)")
    p.add_argument("--cpu-offload", action="store_true", help="sharded state in host RAM (FSDP2 CPU offload)")
    p.add_argument("--variant", default="vid2wam", choices=list(VARIANTS), help="student variant (default vid2wam)")
    p.set_defaults(func=cmd_plan)

    train = subparsers.add_parser("train", help="train the IDM, the video teacher or the student WAM")
    tsub = train.add_subparsers(dest="stage", metavar="STAGE")
    train.set_defaults(func=lambda a: (train.print_help(), 2)[1])

    p = tsub.add_parser("idm", help="inverse dynamics models (action and state)")
    _common(p)
    p.add_argument("--target", default="both", choices=["action", "state", "both"],
                   help="which IDM to train (default both)")
    p.add_argument("--play-cache", default=None, metavar="FILE.npz",
                   help="read idm.play's rollouts from FILE.npz, or simulate them once and write it there, so IDMs "
                        "that differ only in model or training reuse the same play (refused if made for other play)")
    p.set_defaults(func=cmd_train_idm)

    p = tsub.add_parser("teacher", help="image-to-video flow-matching teacher")
    _common(p)
    p.add_argument("--init-from", default=None, metavar="CHECKPOINT",
                   help="start from this teacher checkpoint (e.g. the pretrained teacher) instead of random weights; "
                        "refused (LeakError) if it was trained on a task this regime withholds")
    p.add_argument("--pretrain", action="store_true",
                   help="task-agnostic pretraining: train on every task with demos in --data that the regime does "
                        "not withhold (all their demos), not only --tasks")
    p.add_argument("--snapshots", default="", metavar="STEPS",
                   help="also save the model after these updates (comma-separated, e.g. 100,300,1000) as "
                        "OUT/snapshots/step-NNNNNN: a learning curve from one run (benchmarks/teacher_curves.py)")
    p.set_defaults(func=cmd_train_teacher)

    p = tsub.add_parser("student", help="the student WAM (Vid2WAM, Fast-WAM and the ablations)")
    _common(p)
    p.add_argument(
        "--variant",
        default="vid2wam",
        choices=list(VARIANTS),
        help="which student: vid2wam (the paper's), fastwam (the baseline: real demos only) or an ablation of "
             "Table 5 (default vid2wam)",
    )
    p.add_argument("--pseudo", default=None, help="distillation buffer folder (from `v2w distill`)")
    p.set_defaults(func=cmd_train_student)

    p = subparsers.add_parser("distill", help="build the pseudo-data buffer with a frozen teacher and IDM")
    _common(p)
    p.add_argument("--teacher", default=None, metavar="SPEC",
                   help="which teacher generates the rollouts: a teacher checkpoint folder (from `v2w train teacher`; "
                        "the learned teacher); 'oracle' (the simulator driven by the scripted expert, an upper "
                        "bound); 'degraded:<blur|speckle|jitter|drift|stop>=<0..1>[,...]' (the oracle with a "
                        "controlled generation error); 'oracle-idm' (true actions instead of IDM labels) or "
                        "'oracle-idm:<blur|speckle>=<s>'; or a teacher registered by --plugin or the "
                        "vid2wam.teachers entry-point group")
    p.add_argument("--teacher-checkpoint", default=None, help="checkpoint for a registered teacher that needs one")
    p.add_argument("--teacher-kind", default=None, help=argparse.SUPPRESS)
    p.add_argument("--plugin", action="append", default=[], help="import MODULE first (registers extra teachers)")
    p.add_argument("--idm", required=True, help="IDM folder from `v2w train idm` (with action/ and state/)")
    p.add_argument("--relabel-from", default=None, metavar="BUFFER",
                   help="copy this distillation buffer to --out with labels from --idm (the same teacher videos; "
                        "no --teacher)")
    p.add_argument("--num-frames", type=int, default=None, help="frames per rollout (default: config; 8 s cutoff)")
    p.add_argument("--limit", type=int, default=None, help="only the first N first frames")
    p.add_argument("--quality-rollouts", type=int, default=12,
                   help="compare this many new rollouts (or, with --relabel-from, newly relabelled ones) with the "
                        "expert's from the same initial state (0: off); writes OUT/quality.json")
    p.add_argument("--first-frame-trials", type=int, default=None,
                   help="withheld tasks: roll out from N official init states (default: all)")
    p.add_argument("--first-frame-trial-start", type=int, default=0,
                   help="first of those init states (default 0)")
    p.add_argument("--seen-first-frames", default="demos", choices=["demos", "env", "none"],
                   help="seen tasks' first frames: the served demos' (default), env resets at the "
                        "--first-frame-trials init states (low-data regime: new initial states), or none "
                        "(novel regime: roll out from the withheld tasks' first frames only)")
    p.add_argument("--first-frame-size", type=int, default=None,
                   help="camera size for withheld-task first frames rendered by the env (default: the demos')")
    p.set_defaults(func=cmd_distill)
