"""Shared training machinery: distributed set-up, seeds, AdamW + cosine schedule, sharding,
batch planning, sharded checkpoints and resume.

Runs unchanged under ``torchrun`` (gloo on CPU, nccl on CUDA). Sharding uses PyTorch FSDP2
(``torch.distributed.fsdp.fully_shard``): it ships with the pinned torch (no new dependency),
shards parameters, gradients and AdamW state ZeRO-3 style (the Fast-WAM code uses DeepSpeed
ZeRO through accelerate; FSDP2 gives the same memory saving without a second engine and its
launcher), composes with per-block activation checkpointing, keeps fp32 master weights
under a bf16 ``MixedPrecisionPolicy``, and ``torch.distributed.checkpoint`` saves and reshards
its state for any number of ranks. Gradients are reduce-scattered by FSDP; nothing here
averages them by hand.

Batch semantics follow the paper: ``batch_size`` in a stage's ``train`` section is the GLOBAL
batch per update. Each rank runs ``grad_accum`` micro-batches of ``micro_batch`` samples
(:func:`plan_batch`), and micro-batch ``k`` of the global update draws its samples and noise
from ``step_generator(seed, step, k)``, so one process and N processes see the same samples.
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import os
import pickle
import random
import re
import shutil
import time
from dataclasses import asdict, dataclass

from v2w_policies.extras import require_models

require_models(__name__)  # torch and the model libraries come with vid2wam[models]

import numpy as np
import torch
import torch.distributed as dist
from tqdm.auto import tqdm


@dataclass
class DistEnv:
    rank: int = 0
    world_size: int = 1
    device: str = "cpu"

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def init_distributed(device: str = "cpu") -> DistEnv:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if device == "cpu" and "OMP_NUM_THREADS" not in os.environ:
        # Oversubscribed intra-op threads are catastrophic on a shared CPU (30x slower measured here).
        torch.set_num_threads(max(1, (os.cpu_count() or 2) // world - 1))
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError("config asks for device 'cuda' but no CUDA device is available; pass --device cpu")
    if world > 1:
        if not dist.is_initialized():
            dist.init_process_group("nccl" if device.startswith("cuda") else "gloo")
        rank = dist.get_rank()
        if device.startswith("cuda"):
            local = int(os.environ.get("LOCAL_RANK", "0"))
            torch.cuda.set_device(local)
            device = f"cuda:{local}"
        return DistEnv(rank, world, device)
    return DistEnv(0, 1, device)


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def make_optimizer(params, tcfg: dict) -> torch.optim.Optimizer:
    return torch.optim.AdamW(
        [p for p in params if p.requires_grad],
        lr=float(tcfg["lr"]),
        betas=tuple(tcfg.get("betas", (0.9, 0.999))),
        weight_decay=float(tcfg.get("weight_decay", 0.01)),
    )


def make_scheduler(opt, tcfg: dict, total_steps: int):
    """Linear warm-up then cosine decay to ``min_lr_ratio`` of the peak."""
    warm = int(tcfg.get("warmup_steps", round(float(tcfg.get("warmup_ratio", 0.0)) * total_steps)))
    floor = float(tcfg.get("min_lr_ratio", 0.0))

    def factor(step):
        if step < warm:
            return (step + 1) / max(1, warm)
        prog = (step - warm) / max(1, total_steps - warm)
        return floor + (1 - floor) * 0.5 * (1 + math.cos(math.pi * min(1.0, prog)))

    return torch.optim.lr_scheduler.LambdaLR(opt, factor)


def broadcast_parameters(modules, env: DistEnv) -> None:
    """Rank 0's initial weights everywhere (before sharding: each rank keeps its slice of them)."""
    if env.world_size > 1:
        for m in modules:
            for t in list(m.parameters()) + list(m.buffers()):
                if t.device.type == "meta":
                    continue
                dist.broadcast(t.data, 0)


def agree(flag: bool, env: DistEnv) -> bool:
    """Rank 0's decision on every rank (so collective work that follows runs everywhere or nowhere)."""
    if env.world_size == 1:
        return bool(flag)
    t = torch.tensor([1 if flag else 0], device=env.device)
    dist.broadcast(t, 0)
    return bool(t.item())


def step_generator(seed: int, step: int, micro: int) -> torch.Generator:
    """RNG of micro-batch ``micro`` (0 .. world_size * grad_accum - 1) of update ``step``: the same
    samples and noise whatever the number of ranks, and again after a resume."""
    return torch.Generator().manual_seed(seed * 1_000_003 + step * 7919 + micro * 104_729)


def data_generator(seed: int, step: int, micro: int) -> torch.Generator:
    """RNG that picks micro-batch ``micro``'s samples (in a DataLoader worker); noise uses :func:`step_generator`."""
    return step_generator(seed + 7_777_777, step, micro)


class MicroBatches(torch.utils.data.Dataset):
    """Micro-batches as a dataset keyed by ``(step, micro)``: ``sample_fn(data_generator(...), micro_batch)``.
    Any worker can build any micro-batch, so a DataLoader with workers streams them in order and a resume
    starts at the saved step (the data position) without replaying the ones before."""

    def __init__(self, sample_fn, seed: int, micro_batch: int):
        self.sample_fn, self.seed, self.micro_batch = sample_fn, seed, micro_batch

    def __getitem__(self, key):
        step, micro = key
        return self.sample_fn(data_generator(self.seed, step, micro), self.micro_batch)


class _Keys(torch.utils.data.Sampler):
    def __init__(self, start: int, total: int, rank: int, accum: int):
        self.start, self.total, self.rank, self.accum = start, total, rank, accum

    def __iter__(self):
        for step in range(self.start, self.total):
            for j in range(self.accum):
                yield step, self.rank * self.accum + j

    def __len__(self):
        return (self.total - self.start) * self.accum


def _as_is(batch):
    return batch


def _one_thread(_):
    torch.set_num_threads(1)


def micro_batch_loader(sample_fn, seed: int, plan: "BatchPlan", rank: int, start: int, total: int, workers: int = 0):
    """This rank's micro-batches from update ``start`` on, built by ``workers`` processes (0: in this one)."""
    return torch.utils.data.DataLoader(
        MicroBatches(sample_fn, seed, plan.micro_batch), batch_size=None,
        sampler=_Keys(start, total, rank, plan.grad_accum), num_workers=workers, collate_fn=_as_is,
        prefetch_factor=2 if workers else None, worker_init_fn=_one_thread if workers else None)


# ----------------------------------------------------------------------------- batch planning
@dataclass
class BatchPlan:
    """How a global batch is split: ``global_batch = world_size * grad_accum * micro_batch``."""

    global_batch: int
    world_size: int
    micro_batch: int
    grad_accum: int
    source: str = "config"  # what set the micro-batch: config, memory plan, or the per-rank share

    def describe(self, desc: str) -> str:
        return (f"[{desc}] global batch {self.global_batch} = {self.world_size} rank(s) x {self.grad_accum} "
                f"accumulation step(s) x micro-batch {self.micro_batch} (micro-batch from {self.source})")


def plan_batch(tcfg: dict, world_size: int, max_micro: int | None = None, desc: str = "train") -> BatchPlan:
    """Per-rank micro-batch and accumulation for the config's global ``batch_size``.

    ``micro_batch`` in the config caps the per-rank micro-batch; else ``max_micro`` (the largest that fits
    the memory budget, from :mod:`v2w_policies.training.memory_plan`); else the whole per-rank share."""
    if "grad_accum" in tcfg:
        raise ValueError(f"{desc}.train.grad_accum is no longer read: batch_size is the global batch per update and "
                         "accumulation follows from it, the world size and micro_batch (the per-rank cap); "
                         f"drop grad_accum and set batch_size to the global batch (was batch_size "
                         f"{tcfg.get('batch_size')} x grad_accum {tcfg['grad_accum']})")
    global_batch = int(tcfg["batch_size"])
    if global_batch < 1 or global_batch % world_size:
        raise ValueError(f"{desc}.train.batch_size (the global batch) is {global_batch}, which does not split over "
                         f"{world_size} ranks; use a multiple of the world size")
    per_rank = global_batch // world_size
    cap, source = tcfg.get("micro_batch"), "config"
    if cap in (None, "auto"):
        cap, source = (max_micro, "memory plan") if max_micro else (per_rank, "per-rank share")
    cap = int(cap)
    if cap < 1:
        raise ValueError(
            f"{desc}.train.micro_batch must be a positive integer or auto, got {tcfg.get('micro_batch')!r}"
        )
    micro = max(d for d in range(1, min(cap, per_rank) + 1) if per_rank % d == 0)  # even accumulation steps
    return BatchPlan(global_batch, world_size, micro, per_rank // micro, source)


# ----------------------------------------------------------------------------- sharding (FSDP2)
FSDP_FORWARD_METHODS = ("flow_matching_losses",)
_UNIT_PARENT = re.compile(r"(^|\.)(blocks|layer\d+)$")


def shard_units(model: torch.nn.Module) -> list[torch.nn.Module]:
    """The repeated blocks that are sharded (and checkpointed) one by one: members of a ``blocks``
    ModuleList (Wan transformer blocks) or of a ResNet ``layerN`` stage that are called as modules.
    The student's expert blocks are not (a layer mixes a video and an action block, used piece by
    piece), so the student is one FSDP unit and checkpoints per layer itself."""
    units = []
    for name, mod in model.named_modules():
        if isinstance(mod, (torch.nn.ModuleList, torch.nn.Sequential)) and _UNIT_PARENT.search(name):
            units.extend(c for c in mod.children() if any(True for _ in c.parameters())
                         and type(c).forward is not torch.nn.Module.forward)
    return units


def _checkpointed(forward):
    from torch.utils.checkpoint import checkpoint

    @functools.wraps(forward)
    def run(*args, **kwargs):
        if not torch.is_grad_enabled():
            return forward(*args, **kwargs)
        return checkpoint(forward, *args, use_reentrant=False, **kwargs)

    return run


def enable_activation_checkpointing(model: torch.nn.Module) -> int:
    """Recompute each block's activations in backward instead of keeping them. The block's ``forward``
    is wrapped in place (parameter names unchanged); FSDP's hooks stay outside, so the recompute runs
    with the block's parameters gathered. Returns the number of blocks wrapped."""
    units = shard_units(model)
    if not units and getattr(model, "_supports_gradient_checkpointing", False):
        model.enable_gradient_checkpointing()  # the model checkpoints its own layers (the student)
        return len(getattr(model, "blocks", ()))
    for u in units:
        if not getattr(u, "_v2w_checkpointed", False):
            u.forward = _checkpointed(u.forward)
            u._v2w_checkpointed = True
    return len(units)


def is_sharded(model) -> bool:
    from torch.distributed.fsdp import FSDPModule

    return isinstance(model, FSDPModule)


def shard_model(model: torch.nn.Module, env: DistEnv, bf16: bool, cpu_offload: bool = False) -> torch.nn.Module:
    """FSDP2 in place: every block, then the root (the rest). Moves the model to ``env.device`` block by
    block, so a rank never holds more than one unsharded block besides its shards. bf16 compute with
    fp32 master weights, optimizer state and gradient reduction when ``bf16``."""
    from torch.distributed.device_mesh import init_device_mesh
    from torch.distributed.fsdp import CPUOffloadPolicy, MixedPrecisionPolicy, fully_shard, register_fsdp_forward_method

    device_type = env.device.split(":")[0]
    if not dist.is_initialized():  # one rank, sharded anyway (a GPU run): a single-member process group
        dist.init_process_group("nccl" if device_type == "cuda" else "gloo", store=dist.HashStore(), rank=0,
                                world_size=1)
    mesh = init_device_mesh(device_type, (env.world_size,))
    mp = (
        MixedPrecisionPolicy(param_dtype=torch.bfloat16, reduce_dtype=torch.float32) if bf16 else MixedPrecisionPolicy()
    )
    kw = {"mesh": mesh, "mp_policy": mp}
    if cpu_offload:  # sharded weights, gradients and AdamW state in host RAM; the step runs on the CPU
        kw["offload_policy"] = CPUOffloadPolicy()
    for unit in shard_units(model):
        fully_shard(unit, **kw)
    fully_shard(model, **kw)
    for method in FSDP_FORWARD_METHODS:  # loss methods that call self.forward directly need FSDP's hooks too
        if hasattr(model, method):
            register_fsdp_forward_method(model, method)
    return model


def gather_plain(model: torch.nn.Module, env: DistEnv):
    """A sharded model's full weights as an ordinary (unsharded, CPU) model of the original class on rank 0
    (``None`` elsewhere); collective, so every rank calls it. An unsharded model is returned as is."""
    if not is_sharded(model):
        return model
    from torch.distributed.checkpoint.state_dict import StateDictOptions, get_model_state_dict

    full = get_model_state_dict(model, options=StateDictOptions(full_state_dict=True, cpu_offload=True))
    if not env.is_main:
        return None
    cls = next(c for c in type(model).__mro__[1:] if c.__name__ != "FSDPModule" and not c.__name__.startswith("FSDP"))
    with torch.device("meta"):
        plain = cls.from_config(dict(model.config)) if hasattr(cls, "from_config") else None
    if plain is None:
        raise TypeError(f"cannot rebuild an unsharded {cls.__name__}: it has no from_config")
    plain.load_state_dict(full, strict=True, assign=True)
    buffers = dict(model.named_buffers())
    for name, buf in list(plain.named_buffers()):  # non-persistent buffers are not in the state dict
        if buf.device.type == "meta":
            owner, _, attr = name.rpartition(".")
            plain.get_submodule(owner).register_buffer(attr, buffers[name].detach().cpu().clone(), persistent=False)
    return plain.eval()


def save_model(model, path: str, env: DistEnv) -> None:
    """``save_pretrained`` of a possibly sharded model (collective when sharded; rank 0 writes)."""
    plain = gather_plain(model, env)
    if env.is_main:
        plain.save_pretrained(path)
    if env.world_size > 1:
        dist.barrier()


def sync_running_stats(models, env: DistEnv) -> None:
    """Average BatchNorm running statistics over ranks (each rank updates them from its own micro-batches)."""
    if env.world_size == 1:
        return
    for m in models:
        for mod in m.modules():
            if isinstance(mod, torch.nn.modules.batchnorm._BatchNorm) and mod.running_mean is not None:
                for t in (mod.running_mean, mod.running_var):
                    dist.all_reduce(t, op=dist.ReduceOp.SUM)
                    t.div_(env.world_size)


# ----------------------------------------------------------------------------- weights on disk
def load_safetensors_folder(root: str, weights_name: str = "diffusion_pytorch_model") -> dict:
    """One ``save_pretrained`` folder's weights, single file or diffusers-sharded
    (``NAME-0000k-of-0000n.safetensors`` + ``NAME.safetensors.index.json``), with an error naming what is missing."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    single = os.path.join(root, f"{weights_name}.safetensors")
    index = os.path.join(root, f"{weights_name}.safetensors.index.json")
    if os.path.exists(index):
        with open(index) as f:
            files = sorted(set(json.load(f)["weight_map"].values()))
    elif os.path.exists(single):
        files = [os.path.basename(single)]
    else:
        raise FileNotFoundError(f"{root} holds neither {os.path.basename(single)} nor {os.path.basename(index)} "
                                f"(found: {sorted(os.listdir(root)) if os.path.isdir(root) else 'no such folder'})")
    sd = {}
    for name in files:
        path = os.path.join(root, name)
        if not os.path.exists(path):
            raise FileNotFoundError(f"weight shard {name} listed in {index} is missing from {root}")
        try:
            sd.update(load_file(path))
        except (SafetensorError, OSError) as err:
            raise ValueError(f"weight shard {path} is unreadable (truncated?): {err}") from err
    return sd


# ----------------------------------------------------------------------------- checkpoints
class CheckpointError(RuntimeError):
    pass


def _write_json_atomic(path: str, obj) -> None:
    with open(path + ".part", "w") as f:
        json.dump(obj, f, indent=2)
        f.flush()
        os.fsync(f.fileno())
    os.replace(path + ".part", path)


@contextlib.contextmanager
def _quiet_single_process():
    """DCP warns that it saves "in a single process" on every unsharded save; that is intended here."""
    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="torch.distributed is disabled")
        yield


class _SafeMetadataUnpickler(pickle.Unpickler):
    """Reads ``torch.distributed.checkpoint``'s ``.metadata`` pickle, refusing any global but its own
    record classes, torch sizes/dtypes and paths: a crafted file cannot run code on resume."""

    _MODULES = ("torch.distributed.checkpoint.metadata", "torch.distributed.checkpoint.filesystem")
    _NAMES = {("torch", "Size"), ("torch.serialization", "_get_layout"), ("pathlib", "PosixPath"),
              ("pathlib", "PurePosixPath"), ("pathlib", "WindowsPath"), ("pathlib", "PureWindowsPath"),
              ("collections", "OrderedDict")}

    def find_class(self, module, name):
        obj = None
        if module in self._MODULES and not name.startswith("__"):
            obj = super().find_class(module, name)
            if not isinstance(obj, type):
                obj = None
        elif (module, name) in self._NAMES:
            obj = super().find_class(module, name)
        elif module == "torch" and isinstance(getattr(torch, name, None), torch.dtype):
            obj = getattr(torch, name)
        if obj is None:
            raise pickle.UnpicklingError(f"global {module}.{name} is not allowed in a checkpoint's .metadata")
        return obj


def _safe_reader(path: str):
    """A ``FileSystemReader`` whose metadata is unpickled by :class:`_SafeMetadataUnpickler`."""
    from torch.distributed.checkpoint import FileSystemReader
    from torch.distributed.checkpoint.metadata import StorageMeta

    class SafeReader(FileSystemReader):
        def read_metadata(self, *args, **kwargs):
            with self.fs.create_stream(self._get_metadata_path(kwargs.get("rank")), "rb") as f:
                metadata = _SafeMetadataUnpickler(f).load()
            if getattr(metadata, "storage_meta", None) is None:
                metadata.storage_meta = StorageMeta()
            metadata.storage_meta.load_id = self.load_id
            return metadata

    return SafeReader(path)


def _rng_state() -> dict:
    """This process's RNG state as JSON-able lists (no pickle on disk)."""
    kind, keys, pos, has_gauss, gauss = np.random.get_state()
    version, internal, gauss_next = random.getstate()
    return {"torch": torch.get_rng_state().tolist(),
            "numpy": [kind, keys.tolist(), int(pos), int(has_gauss), float(gauss)],
            "python": [version, list(internal), gauss_next]}


def _set_rng_state(r: dict) -> None:
    torch.set_rng_state(torch.tensor(r["torch"], dtype=torch.uint8))
    kind, keys, pos, has_gauss, gauss = r["numpy"]
    np.random.set_state((kind, np.asarray(keys, dtype=np.uint32), pos, has_gauss, gauss))
    version, internal, gauss_next = r["python"]
    random.setstate((version, tuple(internal), gauss_next))


class Checkpointer:
    """``out/checkpoint-last/``: ``state/`` (``torch.distributed.checkpoint``: every model and the optimizer,
    each rank writing its shards; loads onto any number of ranks, sharded or not), ``rng_rank{r}.json`` and
    ``trainer_state.json`` (step = data position, scheduler, batch plan). Nothing in it is unpickled
    unchecked: tensors load with ``weights_only=True``, the DCP metadata through an allow-list.

    A save writes ``checkpoint-last.tmp/`` (``trainer_state.json`` last), renames ``checkpoint-last`` to
    ``.old``, ``.tmp`` to ``checkpoint-last`` and deletes ``.old``. A kill at any point leaves at least one
    complete checkpoint among the three; :meth:`exists` promotes the newest complete one to
    ``checkpoint-last``. Also resumes checkpoints of the earlier layout
    (``NAME/diffusion_pytorch_model*.safetensors`` + ``optimizer.pt`` + ``rng_rank{r}.pt``)."""

    def __init__(self, out_dir: str, env: DistEnv | None = None):
        self.out = out_dir
        self.env = env or DistEnv()
        self.last = os.path.join(out_dir, "checkpoint-last")

    def _step_of(self, folder: str) -> int | None:
        """The step of a complete checkpoint folder, else None (missing, half-written, or a shard short)."""
        try:
            with open(os.path.join(folder, "trainer_state.json")) as f:
                step = int(json.load(f)["step"])
            if not os.path.exists(os.path.join(folder, "optimizer.pt")):  # the earlier layout has no state/
                self.check(folder)
        except (OSError, ValueError, KeyError, TypeError, CheckpointError):
            return None
        return step

    def recover(self) -> None:
        """Make ``checkpoint-last`` the newest complete checkpoint of a save that was interrupted."""
        if self.env.is_main:
            candidates = [(self._step_of(f), i, f) for i, f in enumerate((self.last, self.last + ".tmp",
                                                                           self.last + ".old"))]
            complete = [c for c in candidates if c[0] is not None]
            if complete:
                step, _, best = max(complete, key=lambda c: (c[0], -c[1]))  # ties: checkpoint-last, then .tmp
                if best != self.last:
                    if os.path.exists(self.last):
                        shutil.rmtree(self.last)  # incomplete (or older): the newer complete one replaces it
                    os.replace(best, self.last)
                    print(f"recovered the checkpoint of step {step} from {os.path.basename(best)} (a save was "
                          "interrupted)", flush=True)
        self._barrier()

    def exists(self) -> bool:
        self.recover()
        return os.path.exists(os.path.join(self.last, "trainer_state.json"))

    def _barrier(self):
        if self.env.world_size > 1:
            dist.barrier()

    def save(self, step: int, models: dict, opt, sched, extra: dict | None = None) -> None:
        import torch.distributed.checkpoint as dcp
        from torch.distributed.checkpoint.state_dict import get_state_dict

        tmp = self.last + ".tmp"
        if self.env.is_main:
            shutil.rmtree(tmp, ignore_errors=True)
            os.makedirs(os.path.join(tmp, "state"))
        self._barrier()
        msd, osd = get_state_dict(torch.nn.ModuleDict(models), opt)  # keys "NAME.param", the same sharded or not
        with _quiet_single_process():
            dcp.save({"model": msd, "optimizer": osd}, checkpoint_id=os.path.join(tmp, "state"))
        with open(os.path.join(tmp, f"rng_rank{self.env.rank}.json"), "w") as f:
            json.dump(_rng_state(), f)
        self._barrier()
        if self.env.is_main:
            _write_json_atomic(os.path.join(tmp, "trainer_state.json"), {
                "step": step, "time": time.time(), "world_size": self.env.world_size, "models": list(models),
                "scheduler": sched.state_dict(), **(extra or {})})
            old = self.last + ".old"
            shutil.rmtree(old, ignore_errors=True)
            if os.path.exists(self.last):
                os.replace(self.last, old)
            os.replace(tmp, self.last)
            shutil.rmtree(old, ignore_errors=True)
        self._barrier()

    def check(self, folder: str | None = None) -> None:
        """Every shard the checkpoint's metadata names exists and is long enough, or an error naming the folder."""
        folder = folder or self.last
        state = os.path.join(folder, "state")
        if not os.path.exists(os.path.join(state, ".metadata")):
            raise CheckpointError(f"checkpoint {folder} is incomplete: {state}/.metadata is missing; "
                                  "delete the folder or pass --no-resume to start over")
        try:
            meta = _safe_reader(state).read_metadata()
        except Exception as err:  # a truncated pickle, or one that names code
            raise CheckpointError(f"checkpoint {folder}: cannot read {state}/.metadata ({err})") from err
        need: dict[str, int] = {}
        for info in meta.storage_data.values():
            need[info.relative_path] = max(need.get(info.relative_path, 0), info.offset + info.length)
        for rel, size in sorted(need.items()):
            path = os.path.join(state, rel)
            if not os.path.exists(path):
                raise CheckpointError(f"checkpoint {folder} is missing shard {rel} (written by one of "
                                      f"{len(need)} ranks); delete the folder or pass --no-resume to start over")
            have = os.path.getsize(path)
            if have < size:
                raise CheckpointError(f"checkpoint {folder}: shard {rel} is truncated ({have} of {size} bytes); "
                                      "delete the folder or pass --no-resume to start over")

    def load(self, models: dict, opt, sched) -> dict:
        with open(os.path.join(self.last, "trainer_state.json")) as f:
            state = json.load(f)
        if os.path.exists(os.path.join(self.last, "optimizer.pt")):
            self._load_legacy(models, opt, sched)
            return state
        import torch.distributed.checkpoint as dcp
        from torch.distributed.checkpoint.state_dict import get_state_dict, set_state_dict

        self.check()
        target = torch.nn.ModuleDict(models)
        msd, osd = get_state_dict(target, opt)
        sd = {"model": msd, "optimizer": osd}
        try:
            with _quiet_single_process():
                dcp.load(sd, storage_reader=_safe_reader(os.path.join(self.last, "state")))
        except Exception as err:
            raise CheckpointError(f"checkpoint {self.last} does not load into this run's models "
                                  f"({', '.join(models)}): {err}") from err
        set_state_dict(target, opt, model_state_dict=sd["model"], optim_state_dict=sd["optimizer"])
        sched.load_state_dict(state["scheduler"])
        self._load_rng()
        return state

    def _load_rng(self) -> None:
        # Not there when resuming on more ranks than wrote it.
        rng = os.path.join(self.last, f"rng_rank{self.env.rank}")
        if os.path.exists(rng + ".json"):
            with open(rng + ".json") as f:
                _set_rng_state(json.load(f))
        elif os.path.exists(rng + ".pt"):  # the earlier, pickled form: tensors and arrays only
            from v2w_envs.tensor_files import load_tensor_file

            r = load_tensor_file(rng + ".pt")
            _set_rng_state({"torch": r["torch"].tolist(), "numpy": list(r["numpy"]), "python": list(r["python"])})

    def _load_legacy(self, models, opt, sched) -> None:
        if any(is_sharded(m) for m in models.values()):
            raise CheckpointError(f"checkpoint {self.last} has the earlier single-process layout; resume it without "
                                  "sharding (one process on the CPU, or train.shard=false), then continue sharded")
        for name, m in models.items():
            m.load_state_dict(load_safetensors_folder(os.path.join(self.last, name)), strict=True)
        from v2w_envs.tensor_files import load_tensor_file

        st = load_tensor_file(os.path.join(self.last, "optimizer.pt"))
        opt.load_state_dict(st["optimizer"])
        sched.load_state_dict(st["scheduler"])
        self._load_rng()


# ----------------------------------------------------------------------------- the loop
class NonFiniteLossError(ValueError):
    """Training hit a NaN/inf loss: stopped at that step rather than training on (and saving) garbage."""


def _batch_sources(batch) -> list[str]:
    """The demo files a batch was drawn from, where the sampler records them (``source_files``)."""
    found: list[str] = []
    stack = [batch]
    while stack:
        item = stack.pop()
        if isinstance(item, dict):
            found += [str(f) for f in item.get("source_files", ()) if f]
        elif isinstance(item, (tuple, list)) and len(item) <= 8:
            stack += list(item)
    return sorted(set(found))


def wants_sharding(tcfg: dict, env: DistEnv) -> bool:
    """``train.shard``: true, false or auto (default: shard on several ranks or on a GPU)."""
    mode = tcfg.get("shard", "auto")
    if mode not in (True, False, "auto"):
        raise ValueError(f"train.shard must be true, false or auto, got {mode!r}")
    return env.world_size > 1 or env.device.startswith("cuda") if mode == "auto" else bool(mode)


def train_loop(
    *,
    step_fn,
    models: dict,
    tcfg: dict,
    out_dir: str,
    env: DistEnv,
    seed: int,
    desc: str,
    eval_fn=None,
    resume: bool = True,
    stop_after: int | None = None,
    extra_state: dict | None = None,
    max_micro: int | None = None,
    sample_fn=None,
    workers: int = 0,
) -> dict:
    """Run ``tcfg["steps"]`` updates; each update runs ``step_fn(step, generator, micro_batch) -> (loss, logs)``
    on every micro-batch this rank owns (see :func:`plan_batch`). With ``sample_fn(generator, micro_batch)
    -> batch`` the samples come from a DataLoader with ``workers`` processes and the call is
    ``step_fn(step, generator, micro_batch, batch)``.

    Models are sharded (FSDP2) when :func:`wants_sharding`, else moved to ``env.device``; after the loop
    ``res["models"]`` holds them unsharded (rank 0; see :func:`gather_plain`). Resumes from
    ``out_dir/checkpoint-last`` when present, on any number of ranks. ``stop_after`` ends this invocation
    after that many updates (used to simulate an interruption). Logged values are averaged over the
    global batch, so rank 0's history is the run's loss curve.
    """
    total = int(tcfg["steps"])
    plan = plan_batch(tcfg, env.world_size, max_micro, desc)
    dtype = str(tcfg.get("dtype", "float32"))
    if dtype not in ("float32", "bfloat16"):
        raise ValueError(f"train dtype must be float32 or bfloat16, got {dtype!r}")
    # BF16 compute (paper precision) only on CUDA; fp32 master weights and optimizer state either way.
    use_bf16 = dtype == "bfloat16" and env.device.startswith("cuda")
    sharded = wants_sharding(tcfg, env) or bool(tcfg.get("cpu_offload", False))
    ckpt_blocks = tcfg.get("activation_checkpointing", "auto")
    if ckpt_blocks not in (True, False, "auto"):
        raise ValueError(f"train.activation_checkpointing must be true, false or auto, got {ckpt_blocks!r}")
    if ckpt_blocks == "auto":  # on by default at paper scale (bf16 on a GPU), off for CPU runs
        ckpt_blocks = use_bf16
    broadcast_parameters(models.values(), env)
    for m in models.values():
        if ckpt_blocks:
            enable_activation_checkpointing(m)
        if sharded:
            shard_model(m, env, use_bf16, cpu_offload=bool(tcfg.get("cpu_offload", False)))
        else:
            m.to(env.device)
    if env.is_main:
        print(plan.describe(desc) + (f"; FSDP2 over {env.world_size} rank(s)" if sharded else "; unsharded")
              + ("; activation checkpointing per block" if ckpt_blocks else ""), flush=True)
    params = [p for m in models.values() for p in m.parameters() if p.requires_grad]
    opt = make_optimizer(params, tcfg)
    sched = make_scheduler(opt, tcfg, total)
    ckpt = Checkpointer(out_dir, env)
    start = 0
    if resume and ckpt.exists():
        state = ckpt.load(models, opt, sched)
        start = int(state["step"])
        if env.is_main:
            print(f"[{desc}] resuming from {ckpt.last} at step {start}/{total} "
                  f"(written by {state.get('world_size', 1)} rank(s))")
    clip = float(tcfg.get("grad_clip", 0) or 0)
    save_every = int(tcfg.get("save_every", max(1, total)))
    logs: dict = {}
    history = []
    bar = tqdm(total=total, initial=start, desc=desc, disable=not env.is_main, dynamic_ncols=True, mininterval=1.0)
    done_here = 0
    step = start
    batches = iter(micro_batch_loader(sample_fn, seed, plan, env.rank, start, total, workers)) if sample_fn else None
    for m in models.values():
        m.train()
    while step < total:
        if stop_after is not None and done_here >= stop_after:
            break
        opt.zero_grad(set_to_none=True)
        sums: dict = {}
        bad_loss = None  # (value, micro-batch, source files) of this update's first non-finite loss
        for j in range(plan.grad_accum):
            micro = env.rank * plan.grad_accum + j  # index of this micro-batch in the global batch
            torch.manual_seed(seed * 31 + step * 17 + micro * 7)  # dropout etc. also replay on resume
            g = step_generator(seed, step, micro)
            with torch.autocast(env.device.split(":")[0], dtype=torch.bfloat16, enabled=use_bf16):
                if batches is None:
                    next_batch = None
                    loss, micro_logs = step_fn(step, g, plan.micro_batch)
                else:
                    next_batch = next(batches)
                    loss, micro_logs = step_fn(step, g, plan.micro_batch, next_batch)
            if not bool(torch.isfinite(loss.detach()).all()) and not bad_loss:
                bad_loss = (float(loss.detach().float().mean()), j,
                            _batch_sources(next_batch) if batches is not None else [])
            (loss / plan.grad_accum).backward()
            for k, v in micro_logs.items():
                sums[k] = sums.get(k, 0.0) + float(v)
        _stop_on_non_finite(bad_loss, step, desc, env)
        sync_running_stats(models.values(), env)
        if clip > 0:
            torch.nn.utils.clip_grad_norm_(params, clip)
        opt.step()
        sched.step()
        step += 1
        done_here += 1
        logs = _mean_logs(sums, plan.grad_accum, env)
        history.append({"step": step, **logs})
        bar.update(1)
        bar.set_postfix({k: f"{v:.4f}" for k, v in list(logs.items())[:4]})
        if eval_fn is not None and (step % int(tcfg.get("eval_every", total)) == 0 or step == total):
            eval_fn(step)
            for m in models.values():
                m.train()
        if step % save_every == 0 or step == total:
            ckpt.save(step, models, opt, sched, {**(extra_state or {}), "batch_plan": asdict(plan)})
    bar.close()
    del batches  # stops the workers
    res = {"step": step, "logs": logs, "history": history, "finished": step >= total, "batch_plan": asdict(plan),
           "sharded": sharded}
    res["models"] = {name: gather_plain(m, env) for name, m in models.items()} if sharded else dict(models)
    if len(history) >= 2:  # mean of the first / last tenth of this invocation's updates
        k = max(1, len(history) // 10)
        for name in history[0]:
            if name != "step" and all(name in h for h in history):
                res.setdefault("first_tenth", {})[name] = sum(h[name] for h in history[:k]) / k
                res.setdefault("last_tenth", {})[name] = sum(h[name] for h in history[-k:]) / k
    return res


def _stop_on_non_finite(bad_loss, step: int, desc: str, env: DistEnv) -> None:
    """Raise (on every rank, so none waits in a collective) if any rank's loss was NaN/inf this update;
    before the optimizer step, so no checkpoint ever holds the damaged weights."""
    flag = torch.tensor([1.0 if bad_loss else 0.0])
    if env.world_size > 1:
        flag = flag.to(env.device)
        dist.all_reduce(flag, op=dist.ReduceOp.MAX)
    if not float(flag.max()):
        return
    if bad_loss:
        value, micro, files = bad_loss
        where = f"batch drawn from {', '.join(files)}" if files else "batch sources not recorded by this stage"
        raise NonFiniteLossError(
            f"[{desc}] update {step + 1}: the loss is {value} (micro-batch {micro} on rank {env.rank}; {where}). "
            "Training stopped before the optimizer step; nothing of this update was saved. Check the data with "
            "`v2w data info --verify`, or lower the learning rate.")
    raise NonFiniteLossError(f"[{desc}] update {step + 1}: another rank's loss is NaN or inf (its message names "
                             "the batch); training stopped before the optimizer step")


def _mean_logs(sums: dict, accum: int, env: DistEnv) -> dict:
    """Per-update logs averaged over this rank's micro-batches and then over ranks (the global batch)."""
    keys = sorted(sums)
    vals = torch.tensor([sums[k] / accum for k in keys], dtype=torch.float64)
    if env.world_size > 1 and keys:
        vals = vals.to(env.device)  # nccl reduces device tensors only
        dist.all_reduce(vals, op=dist.ReduceOp.SUM)
        vals = vals.cpu() / env.world_size
    return {k: float(v) for k, v in zip(keys, vals)}
