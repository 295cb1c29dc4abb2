"""The config schema: every key documented, defaults equal to the code's, one-line errors."""
import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from avmap import settings
from avmap.demo import generator
from avmap.frontend import frames
from avmap.model import clustering, mouth_shapes, training
from avmap.synthesis import baselines, methods, synthesize

REPO = Path(__file__).resolve().parents[1]
SCHEMA = yaml.safe_load((REPO / "workflow" / "schemas" / "config.schema.yaml").read_text())
SECTIONS = {"frontend": frames.FrontEndConfig, "clustering": clustering.ClusteringConfig,
            "fhmm": training.FhmmConfig, "synthesis": synthesize.SynthesisConfig,
            "baselines": baselines.BaselineConfig, "corpus.demo": generator.DemoConfig,
            "mouth_shapes": mouth_shapes.ShapeConfig}


def _keys(node, path=()):
    for key, sub in node.get("properties", {}).items():
        yield path + (key,), sub
        yield from _keys(sub, path + (key,))


def _section(path):
    node = SCHEMA
    for part in path.split("."):
        node = node["properties"][part]
    return node


def test_every_key_is_described_in_the_generated_reference():
    reference = settings.config_reference(SCHEMA)
    assert (REPO / "docs" / "configuration.md").read_text() == reference, \
        "docs/configuration.md is stale: python -m avmap.settings > docs/configuration.md"
    for path, node in _keys(SCHEMA):
        assert node.get("description"), f"{'.'.join(path)} has no description"
        if node.get("type") != "object":
            assert f"| `{path[-1]}` |" in reference, f"{'.'.join(path)} is not in the reference"


@pytest.mark.parametrize("section", SECTIONS)
def test_schema_defaults_are_the_code_defaults(section):
    props = _section(section)["properties"]
    for f in dataclasses.fields(SECTIONS[section]):
        if f.name in props and "default" in props[f.name]:
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            want = list(default) if isinstance(default, tuple) else default
            assert props[f.name]["default"] == want, (section, f.name)
    for name in props:                       # and the schema knows no key the code lacks
        assert name in {f.name for f in dataclasses.fields(SECTIONS[section])}, (section, name)


def test_the_schemas_method_names_are_the_registrys():
    """``synthesis.assembly`` offers auto and every candidate of the method registry, in its
    order, and nothing else; ``synthesis.methods`` the registry's method sets."""
    props = _section("synthesis")["properties"]
    assert props["assembly"]["enum"] == ["auto"] + [m.name for m in methods.REGISTRY.values()
                                                     if m.candidate]
    assert props["methods"]["enum"] == list(methods.METHOD_SETS)


def test_shipped_config_is_valid():
    assert settings.config_errors(yaml.safe_load((REPO / "config.yaml").read_text()), SCHEMA) == []


@pytest.mark.parametrize("change, message", [
    (("clustering", "n_pass11", 40), "clustering: unknown key 'n_pass11'"),
    (("frontend", "lowpass_hz", "fast"), "frontend.lowpass_hz: 'fast' is not of type 'number'"),
    (("synthesis", "assembly", "nearest"), "synthesis.assembly: 'nearest' is not one of"),
    (("fhmm", "n_audio_states", 0), "fhmm.n_audio_states: 0 is less than the minimum of 1"),
    ((None, "results", ""), "results: '' names no folder"),
    ((None, "results", "/"), "results: '/' names no folder"),
    (("clustering", "n_pass1", 100000), "clustering.n_pass1 + n_pass2 = 100040 visual classes "
                                        "make 10004 training jobs"),
    ((None, "results", "/tmp/.."), "results: '/tmp/..' names no folder"),
    (("clustering", "window", 13.0), "clustering.window: 13.0 is not a whole number of frames "
                                     "written as one; write 13"),
    (("clustering", "window", 12), "clustering.window: 12 is even"),
    (("synthesis", "k1", float("nan")), "synthesis.k1 / k2: nan / 0.2 must be finite"),
    (("fhmm", "covariance_type", "full"), "fhmm.covariance_type: 'full' is not one of ['diag']"),
    (("synthesis", "max_delay_ms", 0), "synthesis.max_delay_ms: 0 is less than or equal to"),
])
def test_wrong_keys_types_and_values_give_one_line_naming_the_key(change, message):
    cfg = yaml.safe_load((REPO / "config.yaml").read_text())
    section, key, value = change
    (cfg[section] if section else cfg)[key] = value
    errors = settings.config_errors(cfg, SCHEMA)
    assert len(errors) == 1 and errors[0].startswith(message) and "\n" not in errors[0]


def test_the_pipeline_stops_at_once_on_a_bad_value(tmp_path):
    cfg = yaml.safe_load((REPO / "config.yaml").read_text())
    cfg["frontend"]["deltas"] = "both"
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg))
    snakemake = str(Path(sys.executable).with_name("snakemake"))
    res = subprocess.run([snakemake, "-s", str(REPO / "Snakefile"), "-d", str(tmp_path), "-n"],
                         capture_output=True, text=True)
    assert res.returncode != 0
    assert "invalid config: frontend.deltas: 'both' is not one of ['centred', 'causal']" \
        in res.stderr + res.stdout


def test_em_weights_need_a_positive_sum_and_only_their_ratio_matters():
    cfg = yaml.safe_load((REPO / "config.yaml").read_text())
    cfg["synthesis"].update(k1=0.0, k2=0.0)
    errors = settings.config_errors(cfg, SCHEMA)
    assert len(errors) == 1 and errors[0].startswith("synthesis.k1 + k2 is 0.0")
    cfg["synthesis"].update(k1=8.0, k2=2.0)                       # the same EM as 0.8 / 0.2
    assert settings.config_errors(cfg, SCHEMA) == []


def test_the_demo_generators_minima_are_the_schemas():
    demo = SCHEMA["properties"]["corpus"]["properties"]["demo"]["properties"]
    minima = generator.DemoConfig.MINIMA
    assert minima == {k: demo[k]["minimum"] for k in minima}
    assert generator.DemoConfig.MOCAP_RATE_ABOVE == demo["mocap_rate"]["exclusiveMinimum"]


@pytest.mark.parametrize("flags, message", [
    (["--audio-rate", "4000"], "corpus.demo.audio_rate: 4000 is less than the minimum of 8000"),
    (["--sentences", "0"], "corpus.demo.sentences: 0 is less than the minimum of 1"),
    (["--mocap-rate", "10"], "corpus.demo.mocap_rate: 10.0 Hz must be above 20"),
])
def test_demo_corpus_refuses_bad_settings_before_writing_anything(tmp_path, capsys, flags,
                                                                  message):
    from avmap.app import cli

    out = tmp_path / "corpus"
    assert cli.main(["demo-corpus", str(out), *flags]) == 2
    assert message in capsys.readouterr().err and not out.exists()



def test_the_command_line_parser_loads_no_numerical_stack():
    """``avmap --help`` (and any parse) imports the method registry alone: numpy, scipy,
    pandas, matplotlib and scikit-learn load when a command runs (it took 2.8 s when the
    command line imported every stage)."""
    code = ("import sys; from avmap.app import cli\n"
            "try:\n    cli.main(['--help'])\nexcept SystemExit:\n    pass\n"
            "print(sorted(m for m in ('numpy', 'scipy', 'pandas', 'matplotlib', 'sklearn') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip().splitlines()[-1] == "[]", out


#: pyproject dependencies the workflow's conda environment does without: the workflow
#: engine itself and what only `avmap serve` or `snakemake --report` imports.
NOT_IN_RULES = {"snakemake": "runs the rules, is not run by them",
                "pygments": "snakemake --report's code highlighting",
                "starlette": "avmap serve", "uvicorn": "avmap serve",
                "websockets": "avmap serve"}
#: conda-forge's names for PyPI packages.
CONDA_NAMES = {"matplotlib": "matplotlib-base", "soundfile": "pysoundfile"}


def test_the_workflow_environment_has_every_dependency_the_rules_import():
    """workflow/envs/avmap.yaml (the rules' software under --software-deployment-method
    conda) lists every dependency of pyproject.toml with the same bounds, but those of
    NOT_IN_RULES."""
    import tomllib

    from packaging.requirements import Requirement

    deps = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["dependencies"]
    env = yaml.safe_load((REPO / "workflow" / "envs" / "avmap.yaml").read_text())
    listed = {}
    for entry in env["dependencies"]:
        for spec in entry["pip"] if isinstance(entry, dict) else [entry]:
            req = Requirement(spec.replace(" ", ""))
            listed[req.name.lower()] = req.specifier
    for spec in deps:
        req = Requirement(spec)
        name = req.name.lower()
        if name in NOT_IN_RULES:
            continue
        conda = CONDA_NAMES.get(name, name)
        assert conda in listed, f"{spec}: missing from workflow/envs/avmap.yaml"
        assert listed[conda] == req.specifier, (spec, str(listed[conda]))
