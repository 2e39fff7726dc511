"""``v2w data import``: copy demo files, official LIBERO ones included, into our layout."""

from __future__ import annotations

import os

from v2w_envs import protocol
from v2w_envs.benchmark import BENCHMARKS, get_benchmark
from v2w_envs.data.hdf5.files import json_attr, open_file, inspect
from v2w_envs.data.hdf5.layout import demo_path, find_files
from v2w_envs.data.hdf5.read import read_demo
from v2w_envs.data.hdf5.write import DemoWriter


def import_files(paths, out_dir: str, *, suite: str | None = None, progress: bool = True) -> list[dict]:
    """Copy demo files (official LIBERO ones included) into ``out_dir`` in our layout:
    one file per task under :func:`demo_path`, upright images, paper task ids.
    Re-running skips demos already imported (matched by source file and demo)."""
    from tqdm.auto import tqdm

    hint = protocol.canonical_suite(suite) if suite else None
    results = []
    sources = find_files(paths)
    if not sources:
        raise FileNotFoundError(f"no .hdf5 files found in {', '.join(map(str, paths))}")
    for src in sources:
        info = inspect(src, suite_hint=hint)
        dst = demo_path(out_dir, info.benchmark, info.suite, info.task_id)
        if os.path.abspath(dst) == os.path.abspath(src):
            raise ValueError(f"{src} is already in place in {out_dir}; import into another directory")
        writer = DemoWriter(dst, benchmark=info.benchmark, suite=info.suite, task_id=info.task_id,
                            instruction=info.instruction,
                            env_args={"env_name": _low_data_env_id(info.benchmark),
                                      "type": 1, "env_kwargs": {"imported_from": os.path.abspath(src)}})
        done = _imported_demos(dst) if os.path.exists(dst) else set()
        todo = [d for d in info.demos if (os.path.basename(src), d.key) not in done]

        def episodes(todo=todo, info=info, src=src):
            for d in tqdm(todo, desc=os.path.basename(src), unit="demo", disable=not progress):
                ep = read_demo(src, d.key, info=info)
                ep.meta.update(source_file=os.path.basename(src), source_demo=d.key)
                yield ep, d.success

        with writer:
            if todo:
                writer.append_many(episodes())
        results.append({"source": src, "dest": dst, "suite": info.suite, "task_id": info.task_id,
                        "imported": len(todo), "skipped": len(info.demos) - len(todo),
                        "source_orientation": info.image_orientation})
    return results


def _low_data_env_id(benchmark: str) -> str:
    return get_benchmark(benchmark).env_id("low-data") if benchmark in BENCHMARKS else benchmark


def _imported_demos(path: str) -> set[tuple[str, str]]:
    info = inspect(path)
    out = set()
    with open_file(path) as f:
        for d in info.demos:
            meta = json_attr(f["data"][d.key], "meta", {})
            if "source_file" in meta:
                out.add((meta["source_file"], meta.get("source_demo")))
    return out


