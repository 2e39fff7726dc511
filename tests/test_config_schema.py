"""Every config has a schema: the shipped YAMLs load through it, unknown keys and wrong types fail with the
dotted key (and the nearest valid one), values that would not train fail before any data is read, and the
schema's model sections are the model classes' own arguments and defaults."""

from __future__ import annotations

import copy
import inspect
from pathlib import Path

import pytest

from v2w_policies.configs import BUNDLED, ConfigError, apply_overrides, load_config
from v2w_policies.configs import schema as S

REPO = Path(__file__).resolve().parents[1]
STUDIES = sorted((REPO / "v2w_cli" / "studies").glob("*.yaml")) + [REPO / "v2w_cli" / "quickstart.yaml"]


def test_the_bundled_list_is_the_folder():
    assert set(BUNDLED) == {p.stem for p in (REPO / "v2w_policies" / "configs").glob("*.yaml")}


@pytest.mark.parametrize("name", BUNDLED)
def test_every_training_config_loads_through_the_schema(name):
    cfg = load_config(name)
    typed = S.validate(S.RunConfig, cfg)
    assert typed.student.train.steps == cfg["student"]["train"]["steps"] >= 1
    assert typed.idm.model.width == cfg["idm"]["model"]["width"]


@pytest.mark.parametrize("path", STUDIES, ids=[p.stem for p in STUDIES])
def test_every_study_config_loads_through_the_schema(path):
    from v2w_cli import quickstart

    cfg = quickstart.load_config(path)
    assert S.validate(S.StudyConfig, {k: v for k, v in cfg.items()}).model_config in BUNDLED


MISSPELT = [  # (override, the nearest key the message must suggest)
    ("student.train.stepz=10", "`student.train.steps`"),
    ("studnet.train.steps=10", "`student.train.steps`"),
    ("idm.model.widht=8", "`idm.model.width`"),
    ("teacher.transformer.num_layer=1", "`teacher.transformer.num_layers`"),
    ("teacher.lr=1e-3", "`teacher.train.lr`"),
    ("idm.play.episode_per_task=3", "`idm.play.episodes_per_task`"),
    ("student.modle.chunk_size=4", "`student.model.chunk_size`"),
]


@pytest.mark.parametrize("override, nearest", MISSPELT)
def test_an_unknown_key_names_the_nearest_valid_one(override, nearest):
    with pytest.raises(ConfigError, match="did you mean") as e:
        apply_overrides(load_config("tiny"), [override])
    assert nearest in str(e.value) and override.split("=")[0] in str(e.value)


WRONG = [  # (override, text the message must hold): the key, the expected type or bound, the value
    ("student.train.steps=abc", ["`student.train.steps`", "an integer", "'abc'"]),
    ("student.train.steps=0", ["`student.train.steps`", ">= 1", "got 0"]),
    ("student.model.chunk_size=0", ["`student.model.chunk_size`", ">= 1"]),
    ("teacher.train.batch_size=0", ["`teacher.train.batch_size`", ">= 1"]),
    ("idm.train.lr=0", ["`idm.train.lr`", "> 0"]),
    ("view_size=[32]", ["`view_size`", "a list of 2 integers"]),
    ("idm.model.layers=[1, 0]", ["`idm.model.layers`", ">= 1"]),
    ("student.train.dtype=fp16", ["`student.train.dtype`", "'bfloat16'"]),
    ("teacher.sample_steps=2.5", ["`teacher.sample_steps`", "an integer"]),
    ("data.stream=yes please", ["`data.stream`", "true or false"]),
    ("student=3", ["`student`", "a section"]),
    ("teacher.history_probs=[0.5, 2]", ["`teacher.history_probs`", "<= 1", "[0.5, 2]"]),
]


@pytest.mark.parametrize("override, named", WRONG)
def test_a_wrong_value_names_the_key_and_what_it_must_be(override, named):
    with pytest.raises(ConfigError) as e:
        apply_overrides(load_config("tiny"), [override])
    for text in named:
        assert text in str(e.value), (text, str(e.value))


def test_a_key_valid_in_the_schema_but_absent_from_the_file_can_be_set():
    cfg = apply_overrides(load_config("paper"), ["idm.project=true", "student.train.cpu_offload=true"])
    assert cfg["idm"]["project"] is True and cfg["student"]["train"]["cpu_offload"] is True
    tiny = apply_overrides(load_config("tiny"), ["student.vae.wan_config.z_dim=48"])
    assert tiny["student"]["vae"]["wan_config"] == {"z_dim": 48}


def test_an_unknown_key_in_a_file_names_the_file(tmp_path):
    bad = tmp_path / "mine.yaml"
    bad.write_text("base: tiny\nstudent:\n  train: {stepz: 3}\n")
    with pytest.raises(ConfigError, match=r"mine.yaml: unknown config key `student.train.stepz` \(did you mean "
                                          r"`student.train.steps`"):
        load_config(str(bad))
    bad.write_text("base: tiny\nteacher:\n  train: {grad_accum: 4}\n")
    with pytest.raises(ConfigError, match="no longer read"):
        load_config(str(bad))


def test_a_base_cycle_raises(tmp_path):
    (tmp_path / "self.yaml").write_text("base: self.yaml\nname: x\n")
    with pytest.raises(ConfigError, match="cycle: self.yaml -> self.yaml"):
        load_config(str(tmp_path / "self.yaml"))
    (tmp_path / "a.yaml").write_text("base: b.yaml\n")
    (tmp_path / "b.yaml").write_text("base: a.yaml\n")
    with pytest.raises(ConfigError, match="cycle: a.yaml -> b.yaml -> a.yaml"):
        load_config(str(tmp_path / "a.yaml"))
    (tmp_path / "ok.yaml").write_text("base: tiny\nstudent:\n  train: {steps: 7}\n")  # a base beside the file
    assert load_config(str(tmp_path / "ok.yaml"))["student"]["train"]["steps"] == 7


def test_a_study_checks_its_training_configs_and_overrides(tmp_path):
    import yaml

    from v2w_cli import quickstart

    cfg = yaml.safe_load((REPO / "v2w_cli" / "quickstart.yaml").read_text())
    for key, value, named in [("student_overrides", ["student.train.stepz=3"], "`student.train.steps`"),
                              ("eval_trails", 3, "`eval_trials`"), ("eval_trials", 0, "`eval_trials`"),
                              ("model_config", "tinyy", "'tinyy'"), ("demos_per_task", "ten", "'ten'")]:
        bad = copy.deepcopy(cfg)
        bad[key] = value
        (tmp_path / "q.yaml").write_text(yaml.safe_dump(bad))
        with pytest.raises(ValueError) as e:
            quickstart.load_config(tmp_path / "q.yaml")
        assert named in str(e.value), (key, str(e.value))


def _init_defaults(cls) -> dict:
    return {k: p.default for k, p in inspect.signature(cls.__init__).parameters.items() if k != "self"}


def _schema_defaults(section) -> dict:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in S.defaults_of(section).items()}


def test_model_sections_are_the_model_classes_arguments():
    """A key the schema accepts reaches the model, with the model's own default."""
    pytest.importorskip("torch")
    from diffusers import AutoencoderKLWan, WanTransformer3DModel

    from v2w_policies.models.idm import IDMResNet
    from v2w_policies.models.student import WAMTransformer
    from v2w_policies.models.teacher import TEACHER_DEFAULTS
    from v2w_policies.training.play import DEFAULTS as PLAY_DEFAULTS

    filled_by_code = {"in_channels", "out_channels", "text_dim", "latents_mean", "latents_std"}
    for section, cls in [(S.StudentModelConfig, WAMTransformer), (S.IDMModelConfig, IDMResNet),
                         (S.WanTransformerConfig, WanTransformer3DModel), (S.WanVAEConfig, AutoencoderKLWan)]:
        init = _init_defaults(cls)
        for key, default in _schema_defaults(section).items():
            assert key in init, (section.__name__, key)
            if key not in filled_by_code or section is S.WanVAEConfig and key in ("in_channels", "out_channels"):
                want = list(init[key]) if isinstance(init[key], tuple) else init[key]
                assert default == want, (section.__name__, key, default, want)
    teacher = _schema_defaults(S.TeacherConfig)
    for key, default in TEACHER_DEFAULTS.items():
        if key != "view_size":  # the top-level view_size
            assert teacher[key] == default, key
    assert PLAY_DEFAULTS == _schema_defaults(S.PlayConfig)


def test_config_show_prints_every_field_with_its_doc_and_default(capsys):
    from v2w_cli.main import main

    assert main(["config", "show", "tiny-idm", "--set", "student.train.steps=50"]) == 0
    out = capsys.readouterr().out
    assert "    steps: 50  # optimizer updates (an integer; required)" in out
    assert "  project: false  # clamp predictions" in out and "default, not in the file" in out
    assert "    lr: 0.001  # peak learning rate" in out  # tiny-idm's own lr, merged over tiny's
    n_leaves = sum(1 for k in S.all_keys(S.RunConfig) if S._section_type(S.field_at(S.RunConfig, k)[0]) is None)
    assert sum(1 for line in out.splitlines() if ": " in line and "#" in line) >= n_leaves - 20
    assert main(["config", "show", "metaworld-lowdata"]) == 0
    assert 'regime: "low-data"' in capsys.readouterr().out
    assert main(["config", "show", "tiny", "--set", "student.train.stepz=1"]) == 2
    assert "did you mean `student.train.steps`" in capsys.readouterr().err
