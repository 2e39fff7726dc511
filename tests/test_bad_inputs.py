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
import shlex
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
        # masked entries: numpy's NaN and range checks would skip them
        (np.ma.masked_array(np.r_[np.nan, np.zeros(d - 1)], mask=np.r_[True, np.zeros(d - 1, bool)]), "masked"),
        (np.ma.masked_array(np.r_[5.0, np.zeros(d - 1)], mask=np.r_[True, np.zeros(d - 1, bool)]), "masked"),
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


@pytest.mark.parametrize("k", range(12))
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
    conn = sqlite3.connect(d / "otherschema.db")  # an 'episodes' table, but not ours
    conn.execute("CREATE TABLE episodes (id INTEGER PRIMARY KEY, name TEXT)")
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
    for n, (old, new) in SUITE_FILES.items():
        text = base.format(n=n)
        (d / f"{n}.yaml").write_bytes((text.replace(old, new) if old else text + new).encode("latin-1"))
    # A module a 'module:Env' env_id would import from the working directory: it must never run.
    (d / "evilmod.py").write_text("import pathlib\npathlib.Path(__file__).with_name('IMPORTED').write_text('x')\n")
    # Training and study configs with one bad key each (checked before any data is read).
    (d / "selfbase.yaml").write_text("base: selfbase.yaml\n")
    (d / "stepz.yaml").write_text("base: tiny\nstudent:\n  train: {stepz: 3}\n")
    (d / "study.yaml").write_text((Path(__file__).resolve().parents[1] / "v2w_cli" / "quickstart.yaml").read_text()
                                  .replace("eval_trials:", "eval_trails:"))
    return d


# Suite files, each the Meta-World base suite with one edit: (old text, new text) or (None, appended text).
SUITE_FILES = {
    "seed2e63": (None, "seeds: [9223372036854775808]\n"),
    "negseed": (None, "seeds: [-1]\n"),
    "paper5": (None, "paper_table: 5\n"),
    "latin1": (None, "description: caf\xe9 au lait\n"),
    "bigimage": ("image_size: 32", "image_size: 100000"),
    "badenvkw": (None, "env_kwargs: {bogus_kwarg: 1}\n"),
    "human": (None, "env_kwargs: {render_mode: human}\n"),
    "ownedkw": (None, "env_kwargs: {task: push-v3}\n"),
    "notasks": ("tasks: [reach-v3]", "tasks: []"),
    "duptasks": ("tasks: [reach-v3]", "tasks: [reach-v3, push-v3, reach-v3]"),
    "dupkey": (None, "image_size: 64\n"),
    "noname": ("name: noname", "name: ''"),
    "modenv": ("env_id: Vid2WAM/MetaWorldLowData-v0", "env_id: evilmod:Env"),
    "unregistered": ("env_id: Vid2WAM/MetaWorldLowData-v0", "env_id: Vid2WAM/NoSuchEnv-v0"),
}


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
    ("eval smoke-metaworld --policy random --workers 0 --db {d}/otherschema.db", 2,
     "otherschema.db': has an 'episodes' table of another schema"),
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
    # a suite is validated whole, naming its file and key, before the database is touched
    ("eval {d}/seed2e63.yaml --policy random --db {d}/new.db", 2, "seed2e63.yaml: seeds must be integers in 0.."),
    ("eval {d}/negseed.yaml --policy random --db {d}/new.db", 2, "negseed.yaml: seeds must be integers"),
    ("eval {d}/paper5.yaml --policy random --db {d}/new.db", 2, "paper5.yaml: paper_table must be"),
    ("eval {d}/latin1.yaml --policy random --db {d}/new.db", 2, "latin1.yaml: not UTF-8"),
    ("eval {d}/bigimage.yaml --policy random --db {d}/new.db", 2, "bigimage.yaml: image_size must be in 8-2048"),
    ("eval {d}/badenvkw.yaml --policy random --db {d}/new.db", 2, "env_kwargs ['bogus_kwarg'] are not arguments"),
    ("eval {d}/human.yaml --policy random --db {d}/new.db", 2, "human.yaml: env_kwargs.render_mode"),
    ("eval {d}/ownedkw.yaml --policy random --db {d}/new.db", 2, "ownedkw.yaml: env_kwargs may not set ['task']"),
    ("eval {d}/notasks.yaml --policy random --db {d}/new.db", 2, "notasks.yaml: tasks must be a non-empty list"),
    ("eval {d}/duptasks.yaml --policy random --db {d}/new.db", 2, "tasks lists 'reach-v3' more than once"),
    ("eval {d}/dupkey.yaml --policy random --db {d}/new.db", 2, "key 'image_size' is given twice"),
    ("eval {d}/noname.yaml --policy random --db {d}/new.db", 2, "noname.yaml: name must be a non-empty string"),
    ("eval {d}/modenv.yaml --policy random --db {d}/new.db", 2, "--plugin MODULE"),
    ("eval {d}/unregistered.yaml --policy random --db {d}/new.db", 2, "'Vid2WAM/NoSuchEnv-v0' is not registered"),
    ("eval liberoplus_smoke --policy random --trials 1000000000 --db {d}/new.db", 2, "use at most 50"),
    ("eval smoke-metaworld --policy random --act-timeout -1 --db {d}/new.db", 2, "got -1.0"),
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
    ("data collect --benchmark metaworld --tasks '' --out {d}/c", 2, "--tasks '' names no task"),
    ("data collect --benchmark metaworld --tasks , --out {d}/c", 2, "--tasks ',' names no task"),
    ("data collect --benchmark metaworld --tasks 20 --max-steps 0 --out {d}/c", 2, "--max-steps must be a positive"),
    ("data collect --benchmark metaworld --tasks 20 --max-steps -3 --out {d}/c", 2, "got -3"),
    ("eval smoke-metaworld --policy random --video-dir {d}/text.db --workers 0 --db {d}/new.db", 2,
     "--video-dir 'text.db' is a file"),
    # Training configs: every key and value is checked against the schema before any data is read
    # (--data points at an empty folder, so a run that got past the check would fail on the data instead).
    ("train student --data {d}/emptydir --set student.train.stepz=10 --out {d}/o", 2,
     "did you mean `student.train.steps`"),
    ("train student --data {d}/emptydir --set studnet.train.steps=10 --out {d}/o", 2,
     "did you mean `student.train.steps`"),
    ("train student --data {d}/emptydir --set student.train.steps=abc --out {d}/o", 2, "got 'abc'"),
    ("train student --data {d}/emptydir --set student.train.steps=0 --out {d}/o", 2,
     "`student.train.steps` must be >= 1"),
    ("train student --data {d}/emptydir --set student.model.chunk_size=0 --out {d}/o", 2,
     "`student.model.chunk_size`"),
    ("train idm --data {d}/emptydir --set idm.model.widht=8 --out {d}/o", 2, "did you mean `idm.model.width`"),
    ("train idm --data {d}/emptydir --set idm.play.episodes_per_task=-1 --out {d}/o", 2, "got -1"),
    ("train teacher --data {d}/emptydir --set teacher.train.lr=-1 --out {d}/o", 2, "`teacher.train.lr` must be > 0"),
    ("train teacher --data {d}/emptydir --set teacher.train.grad_accum=4 --out {d}/o", 2, "no longer read"),
    ("train teacher --data {d}/emptydir --set teacher.lr=1e-3 --out {d}/o", 2, "did you mean `teacher.train.lr`"),
    ("train teacher --data {d}/emptydir --set text_encoder.kind=clip --out {d}/o", 2, "got 'clip'"),
    ("train teacher --data {d}/emptydir --set teacher.prediction=x0 --out {d}/o", 2, "'x0'"),
    ("train teacher --data {d}/emptydir --snapshots 100,abc --out {d}/o", 2, "'100,abc'"),
    ("train teacher --data {d}/emptydir --snapshots 0,100 --out {d}/o", 2, "positive integers"),
    ("train idm --data {d}/emptydir --set view_size=[32] --out {d}/o", 2, "got [32]"),
    ("train idm --data {d}/emptydir --set student.train.batch_size=two --out {d}/o", 2, "got 'two'"),
    ("train student --data {d}/emptydir --config {d}/selfbase.yaml --out {d}/o", 2, "cycle"),
    ("train student --data {d}/emptydir --config {d}/stepz.yaml --out {d}/o", 2, "did you mean `student.train.steps`"),
    ("plan --set teacher.transformer.num_layer=2", 2, "did you mean `teacher.transformer.num_layers`"),
    ("config show tiny --set idm.train.eval_evry=5", 2, "did you mean `idm.train.eval_every`"),
    ("quickstart --config {d}/study.yaml --out {d}/q", 2, "did you mean `eval_trials`"),
]


@pytest.mark.parametrize(
    "argv, rc, named", CLI_ROWS, ids=[r[0].split(" --db")[0].replace("{d}/", "") for r in CLI_ROWS]
)
def test_bad_cli_inputs(bad, argv, rc, named, capsys, monkeypatch):
    from v2w_cli.main import main

    monkeypatch.chdir(bad)
    before = _snapshot(bad)
    code = main([a.replace("{d}", str(bad)) for a in shlex.split(argv)])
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
    n = len(KWARG_ROWS) + 2 * len(RESET_ROWS) + 2 * 12 + 2 * 3 + len(CLI_ROWS)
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


# ----------------------------------------------------------------------------- observations after close()
CLOSE_FAMILIES = {
    "metaworld": lambda: gym.make(MW, task="reach-v3", image_size=32),
    "libero": lambda: gym.make(LIBERO, suite="goal", task_id=9, image_size=32),
    "libero-plus": lambda: gym.make(PLUS, suite="goal", task_id=9, catalog="procedural", factor="light", variant=1,
                                    image_size=32),
}


@pytest.mark.parametrize("family", CLOSE_FAMILIES)
def test_an_observation_stays_readable_after_close(family):
    # Ordinary Gymnasium use: keep the first observation, close the env, look at it later.
    env = CLOSE_FAMILIES[family]()
    first, _ = env.reset(options={"trial": 0})
    zero = np.zeros(env.action_space.shape, np.float32)
    if family != "metaworld":
        zero[-1] = -1.0
    second = env.step(zero)[0]
    kept_agentview = np.array(second["agentview"])  # read before close: the reference for a late read
    after_step = env.step(zero)[0]
    env.close()
    for obs in (first, second, after_step):
        for key in ("agentview", "wrist"):
            img = obs[key]
            assert img.shape == (32, 32, 3) and img.dtype == np.uint8 and img.any(), (family, key)
    np.testing.assert_array_equal(second["agentview"], kept_agentview)
    assert not np.array_equal(first["agentview"], np.zeros_like(first["agentview"]))
    with pytest.raises(RuntimeError, match="call reset"):  # the env itself stays closed
        env.step(zero)
