"""The bad-input table: every row is one wrong input a user can give.

Each row asserts the error type and that the message names the bad value (or
the bad file), and the CLI rows also that the error is one line without a
traceback and that nothing was written. The rows cover env kwargs, reset
options, actions and call order (LIBERO, LIBERO-Plus and Meta-World through
``gym.make``), CLI flags, suite YAML, demo files, results databases and
checkpoints. Each row is one bad input of a user probe of every entry point.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import v2w_envs  # noqa: F401

MW = "Vid2WAM/MetaWorldLowData-v0"
LIBERO = "Vid2WAM/LiberoLowData-v0"
PLUS = "Vid2WAM/LiberoPlus-v0"

# ----------------------------------------------------------------------------- env kwargs
# (id, kwargs, text the message must contain)
KWARG_ROWS = [
    (MW, dict(task="reach-v3", max_steps=0), "got 0"),
    (MW, dict(task="reach-v3", max_steps=-5), "got -5"),
    (MW, dict(task="reach-v3", max_steps=2.7), "got 2.7"),
    (MW, dict(task="reach-v3", max_steps=True), "got True"),
    (MW, dict(task="reach-v3", max_steps="abc"), "got 'abc'"),
    (MW, dict(task="reach-v3", image_size=0), "got 0"),
    (MW, dict(task="reach-v3", image_size=64.0), "got 64.0"),
    (MW, dict(task="reach-v3", image_size="64"), "got '64'"),
    (MW, dict(task="bogus-v3"), "bogus"),
    (MW, dict(task_id=50), "50"),
    (MW, dict(task_id="3"), "'3'"),
    (MW, dict(task="reach-v3", step_protocol="fast"), "'fast'"),
    (MW, dict(task="reach-v3", render_mode="depth_array"), "'depth_array'"),
    (MW, dict(task="reach-v3", split="ml45"), "'ml45'"),
    (LIBERO, dict(suite="goal", max_steps=0), "got 0"),
    (LIBERO, dict(suite="goal", max_steps=-5), "got -5"),
    (LIBERO, dict(suite="goal", max_steps=2.7), "got 2.7"),
    (LIBERO, dict(suite="goal", max_steps=True), "got True"),
    (LIBERO, dict(suite="goal", max_steps="abc"), "got 'abc'"),
    (LIBERO, dict(suite="goal", max_steps="12"), "got '12'"),
    (LIBERO, dict(suite="bogus"), "'bogus'"),
    (LIBERO, dict(suite="goal", task_id=10), "10"),
    (LIBERO, dict(suite="goal", task_id=1.5), "1.5"),
    (LIBERO, dict(suite="goal", image_size=8), "got 8"),
    (LIBERO, dict(suite="goal", image_size=True), "got True"),
    (LIBERO, dict(suite="goal", step_protocol="fast"), "'fast'"),
    (LIBERO, dict(suite="goal", render_mode="depth_array"), "'depth_array'"),
    (PLUS, dict(suite="goal", task_id=3, catalog="procedural", factor="wind", variant=0), "'wind'"),
    (PLUS, dict(suite="goal", task_id=3, catalog="procedural", factor="light", variant=10**6), "1000000"),
    (PLUS, dict(suite="goal", task_id=3, catalog="procedural", factor="light", variant=0, max_steps=-5), "got -5"),
]


@pytest.mark.parametrize("env_id, kwargs, named", KWARG_ROWS, ids=[f"{e.split('/')[1]}-{k}" for e, k, _ in KWARG_ROWS])
def test_bad_env_kwargs(env_id, kwargs, named):
    with pytest.raises(ValueError) as err:
        gym.make(env_id, **kwargs)
    assert named in str(err.value), str(err.value)


# ----------------------------------------------------------------------------- reset options
RESET_ROWS = [
    ("trial", "'trial'"), (["trial"], "['trial']"), ({"trail": 0}, "trail"), ({"trial": 50}, "50"),
    ({"trial": -1}, "-1"), ({"trial": 1.5}, "1.5"), ({"trial": "3"}, "'3'"), ({"trial": True}, "True"),
]
ENV_FACTORIES = {
    "metaworld": lambda **kw: gym.make(MW, task="reach-v3", image_size=32, **kw),
    # LIBERO checks options before it builds the simulator, so these rows cost no sim.
    "libero": lambda **kw: gym.make(LIBERO, suite="goal", task_id=9, image_size=32, **kw),
}


@pytest.mark.parametrize("family", ENV_FACTORIES)
@pytest.mark.parametrize("options, named", RESET_ROWS, ids=[repr(o) for o, _ in RESET_ROWS])
def test_bad_reset_options(family, options, named):
    env = ENV_FACTORIES[family]()
    with pytest.raises(ValueError) as err:
        env.reset(options=options)
    assert named in str(err.value), str(err.value)
    env.close()


# ----------------------------------------------------------------------------- actions and call order
def _actions(d):
    return [
        (np.array(["0"] * d), "str"), (np.zeros(d, bool), "bool"), (np.zeros(d, complex), "complex"),
        (None, "None"), (np.zeros(d - 1), f"({d - 1},)"), (np.zeros((1, d)), f"(1, {d})"),
        (np.r_[np.nan, np.zeros(d - 1)], "nan"), (np.r_[np.zeros(d - 1), np.inf], "inf"),
        (np.r_[np.zeros(d - 1), 1.5], "1.5"), (np.r_[-7.0, np.zeros(d - 1)], "-7"),
    ]


@pytest.fixture(scope="module")
def mw_env():
    env = gym.make(MW, task="reach-v3", image_size=32, max_steps=3)
    yield env
    env.close()


@pytest.fixture(scope="module")
def libero_env():
    env = gym.make(LIBERO, suite="goal", task_id=9, image_size=32, max_steps=3)
    yield env
    env.close()


@pytest.mark.parametrize("k", range(10))
@pytest.mark.parametrize("family", ["metaworld", "libero"])
def test_bad_actions(family, k, request):
    env = request.getfixturevalue("mw_env" if family == "metaworld" else "libero_env")
    env.reset(options={"trial": 0})
    action, named = _actions(env.action_space.shape[0])[k]
    with pytest.raises(ValueError) as err:
        env.step(action)
    assert named in str(err.value), str(err.value)


@pytest.mark.parametrize("family", ["metaworld", "libero"])
def test_step_after_the_end_and_after_a_failed_reset(family, request):
    env = request.getfixturevalue("mw_env" if family == "metaworld" else "libero_env")
    zero = np.zeros(env.action_space.shape, np.float32)
    env.reset(options={"trial": 0})
    flags = [env.step(zero)[3] for _ in range(3)]
    assert flags == [False, False, True]
    with pytest.raises(RuntimeError, match="episode has ended"):  # same behaviour in both families
        env.step(zero)
    with pytest.raises(ValueError, match="50"):
        env.reset(options={"trial": 50})
    with pytest.raises(RuntimeError, match="call reset"):  # the failed reset did not start an episode
        env.step(zero)
    env.reset(options={"trial": 1})  # and a valid reset recovers (gymnasium's checker used to break here)
    assert env.step(zero)[3] is False


# ----------------------------------------------------------------------------- fixtures for the CLI rows
@pytest.fixture(scope="module")
def bad(tmp_path_factory):
    import sqlite3

    d = tmp_path_factory.mktemp("bad")
    (d / "text.db").write_text("this is not a database at all")
    (d / "random.db").write_bytes(np.random.default_rng(0).integers(0, 256, 4096, np.uint8).tobytes())
    (d / "empty0.db").write_bytes(b"")
    (d / "adir").mkdir()
    (d / "emptydir").mkdir()
    conn = sqlite3.connect(d / "notables.db")
    conn.execute("CREATE TABLE foo (x)")
    conn.commit()
    conn.close()
    (d / "random.hdf5").write_bytes(np.random.default_rng(1).integers(0, 256, 10000, np.uint8).tobytes())
    (d / "text.hdf5").write_text("not hdf5")
    # Student checkpoints: malformed wam_config.json; a safetensors file cut in half.
    from safetensors.numpy import save_file

    for name in ("ck_badjson", "ck_trunc", "ck_trunc100"):
        (d / name / "model").mkdir(parents=True)
        (d / name / "wam_config.json").write_text('{"variant": "fastwam"}')
        save_file(
            {"w": np.zeros((64, 64), np.float32)}, str(d / name / "model" / "diffusion_pytorch_model.safetensors")
        )
    (d / "ck_badjson" / "wam_config.json").write_text("{not json")
    for name, size in (("ck_trunc", None), ("ck_trunc100", 100)):
        f = d / name / "model" / "diffusion_pytorch_model.safetensors"
        data = f.read_bytes()
        f.write_bytes(data[: size or len(data) // 2])
    # Suite YAMLs with one bad value each.
    base = "name: {n}\nbenchmark: metaworld\nregime: low-data\nenv_id: Vid2WAM/MetaWorldLowData-v0\n" \
           "tasks: [reach-v3]\nimage_size: 32\n"
    for n, extra in [("trials60", "trials: 60\n"), ("steps", "max_steps: -5\n"),
                     ("envsteps", "trials: 1\nenv_kwargs: {max_steps: -5}\n"),
                     ("envsize", "trials: 1\nenv_kwargs: {image_size: 0}\n"), ("seeds", "seeds: [1, 1]\n"),
                     ("libsteps", "trials: 1\nenv_kwargs: {max_steps: -5}\n")]:
        text = base.format(n=n) + extra
        if n == "libsteps":
            text = (
                text.replace("metaworld", "libero")
                .replace("Vid2WAM/MetaWorldLowData-v0", "Vid2WAM/LiberoLowData-v0")
                .replace("tasks: [reach-v3]", "task_suites: [goal]\ntasks: {goal: [9]}")
            )
        (d / f"{n}.yaml").write_text(text)
    (d / "bench.yaml").write_text("name: bench\nbenchmark: calvin\nregime: low-data\nenv_id: X\n")
    return d


def _snapshot(d: Path) -> dict:
    return {str(p.relative_to(d)): (hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir")
            for p in sorted(d.rglob("*"))}


# (argv with {d} for the fixture folder, exit code, text the one-line error must contain)
CLI_ROWS = [
    ("eval smoke-metaworld --policy random --trials 60 --workers 0 --db {d}/new.db", 2, "--trials 60"),
    ("eval smoke-metaworld --policy random --trials 0 --workers 0 --db {d}/new.db", 2, "got 0"),
    ("eval smoke-metaworld --policy random --workers -1 --db {d}/new.db", 2, "got -1"),
    ("eval smoke-metaworld --policy random --shard 5/4 --db {d}/new.db", 2, "'5/4'"),
    ("eval smoke-metaworld --policy random --shard x --db {d}/new.db", 2, "'x'"),
    ("eval smoke-metaworld --policy nosuch --db {d}/new.db", 2, "'nosuch'"),
    ("eval smoke-metaworld --policy random --plugin {d}/missing.py --db {d}/new.db", 2, "missing.py"),
    ("eval smoke-metaworld --policy random --plugin no_such_module_xyz --db {d}/new.db", 2, "no_such_module_xyz"),
    ("eval smoke-metaworld --policy random --checkpoint {d}/nope --db {d}/new.db", 2, "nope"),
    ("eval smoke-metaworld --policy random --video-episodes bogus --video-dir {d}/v --db {d}/new.db", 2, "'bogus'"),
    ("eval smoke-metaworld --policy random --policy-arg noequals --db {d}/new.db", 2, "'noequals'"),
    ("eval no-such-suite --policy random --db {d}/new.db", 2, "no-such-suite"),
    ("eval smoke-metaworld --policy random --workers 0 --db {d}/adir", 2, "adir"),
    ("eval smoke-metaworld --policy random --workers 0 --db {d}/text.db", 2, "text.db"),
    ("eval smoke-metaworld --policy random --workers 0 --db {d}/random.db", 2, "random.db"),
    ("eval smoke-metaworld --policy random --workers 0 --db {d}/notables.db", 2, "notables.db"),
    ("eval smoke-metaworld --policy fastwam --checkpoint {d}/ck_badjson --workers 0 --db {d}/new.db", 2,
     "ck_badjson/wam_config.json"),
    ("eval smoke-metaworld --policy fastwam --checkpoint {d}/ck_trunc --workers 1 --db {d}/new.db", 2,
     "ck_trunc/model/diffusion_pytorch_model.safetensors"),
    ("eval smoke-metaworld --policy vid2wam --checkpoint {d}/ck_trunc100 --workers 0 --db {d}/new.db", 2,
     "ck_trunc100/model/diffusion_pytorch_model.safetensors"),
    ("eval {d}/trials60.yaml --policy random --db {d}/new.db", 2, "trials 0..59"),
    ("eval {d}/steps.yaml --policy random --db {d}/new.db", 2, "got -5"),
    ("eval {d}/envsteps.yaml --policy random --db {d}/new.db", 2, "env_kwargs.max_steps"),
    ("eval {d}/libsteps.yaml --policy random --db {d}/new.db", 2, "env_kwargs.max_steps"),
    ("eval {d}/envsize.yaml --policy random --db {d}/new.db", 2, "env_kwargs.image_size"),
    ("eval {d}/seeds.yaml --policy random --db {d}/new.db", 2, "[1, 1]"),
    ("eval {d}/bench.yaml --policy random --db {d}/new.db", 2, "'calvin'"),
    ("leaderboard --db {d}/text.db --out {d}/lb --no-figures --print none", 2, "text.db"),
    ("leaderboard --db {d}/random.db --out {d}/lb --no-figures --print none", 2, "random.db"),
    ("leaderboard --db {d}/empty0.db --out {d}/lb --no-figures --print none", 2, "empty0.db"),
    ("leaderboard --db {d}/notables.db --out {d}/lb --no-figures --print none", 2, "notables.db"),
    ("leaderboard --db {d}/adir --out {d}/lb --no-figures --print none", 2, "adir"),
    ("leaderboard --db {d}/missing.db --out {d}/lb --no-figures --print none", 2, "missing.db"),
    ("leaderboard --db {d}/missing.db --out {d}/lb --no-figures --print bogus", 2, "Valid tables: summary, libero"),
    ("leaderboard --db {d}/missing.db --out {d}/text.db --print none", 2, "--out 'text.db' is a file"),
    ("leaderboard --db {d}/missing.db --out {d}/lb --min-episodes 0", 2, "got 0"),
    ("results list --db {d}/text.db", 2, "text.db"),
    ("results list --db {d}/empty0.db", 2, "empty0.db"),
    ("results list --db {d}/notables.db", 2, "notables.db"),
    ("results merge {d}/text.db --into {d}/merged.db", 2, "text.db"),
    ("data info {d}/emptydir", 2, "emptydir"),
    ("data info {d}/missing.hdf5", 2, "missing.hdf5"),
    ("data info {d}/random.hdf5", 1, "random.hdf5"),
    ("data info {d}/text.hdf5", 1, "text.hdf5"),
    ("data collect --benchmark bogus --out {d}/c", 2, "'bogus'"),
    ("data collect --benchmark metaworld --tasks 99 --out {d}/c", 2, "99"),
    ("data collect --benchmark metaworld --tasks 20 --demos-per-task 0 --out {d}/c", 2, "got 0"),
]


@pytest.mark.parametrize(
    "argv, rc, named", CLI_ROWS, ids=[r[0].split(" --db")[0].replace("{d}/", "") for r in CLI_ROWS]
)
def test_bad_cli_inputs(bad, argv, rc, named, capsys, monkeypatch):
    from v2w_cli.main import main

    monkeypatch.chdir(bad)
    before = _snapshot(bad)
    code = main([a.replace("{d}", str(bad)) for a in argv.split()])
    out, err = capsys.readouterr()
    assert code == rc, (out, err)
    if rc == 2:
        lines = [line for line in err.splitlines() if line.strip()]
        assert len(lines) == 1 and lines[0].startswith("v2w ") and " error: " in lines[0], err
    else:  # data info reports each file on stdout and exits 1
        lines = [line for line in (out + err).splitlines() if "ERROR" in line or "error" in line]
        assert lines, (out, err)
    assert "Traceback" not in out + err
    assert named.replace("{d}/", "") in (out + err).replace(str(bad) + "/", ""), (out, err)
    assert _snapshot(bad) == before, "a rejected command wrote or changed a file"


def test_table_size():
    n = len(KWARG_ROWS) + 2 * len(RESET_ROWS) + 2 * 10 + 2 * 3 + len(CLI_ROWS)
    assert n >= 60, n


@pytest.mark.parametrize("family", ENV_FACTORIES)
def test_a_first_reset_that_raises_does_not_break_later_steps(family):
    # gymnasium 1.4's passive env checker broke every step after this; the ids register without it.
    env = ENV_FACTORIES[family]()
    with pytest.raises(ValueError, match="50"):
        env.reset(options={"trial": 50})
    if family == "libero":  # the options are checked before LIBERO builds its simulator: stop here
        env.close()
        return
    env.reset(options={"trial": 0})
    assert env.step(np.zeros(env.action_space.shape, np.float32))[3] is False
    env.close()
