"""The Kubernetes configuration, checked without a cluster (issue 25, finding 8).

``hub/kubernetes/config.yaml`` merged over the pinned chart's defaults (Helm's own merge) must
validate against the chart's schema (``hub/kubernetes/chart-4.4.0/``, the chart's public files
with its licence); the settings both hubs share (culling, JupyterLab's overrides) come from
the one-machine hub's single source (``hub/hub_settings.py``, ``hub/overrides.json``); kernels
use TCP in a pod; the network policy lets nbgitpuller reach the campus git host; the
``workshop-data`` ReadOnlyMany claim is made by a manifest of the repository. What no test
here can say (README): that the image builds, that the chart installs, that the policy's
address is your git host's.
"""

from __future__ import annotations

import copy
import importlib.util
import ipaddress
import json
import re
import sys
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

import pytest
import yaml
from jsonschema import Draft7Validator
from traitlets.config import Config

ROOT = Path(__file__).resolve().parents[1]
HUB = ROOT / "hub"
KUBERNETES = HUB / "kubernetes"
CHART_VERSION = "4.4.0"
CHART = KUBERNETES / f"chart-{CHART_VERSION}"
SHARED_CHART = ROOT.parent / "shared" / f"z2jh-chart-{CHART_VERSION}"
if not SHARED_CHART.is_dir():
    SHARED_CHART = Path("/work/shared") / f"z2jh-chart-{CHART_VERSION}"


def load_module(name, path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


settings = load_module("hub_settings", HUB / "hub_settings.py")
generator = load_module("workbook_kubernetes_generate", KUBERNETES / "generate.py")


def helm_merge(base, override):
    """Helm's merge of a values file over the chart's defaults: maps merge key by key, a
    null deletes the key, anything else (lists included) replaces."""
    merged = copy.deepcopy(base)
    for key, value in override.items():
        if value is None:
            merged.pop(key, None)
        elif isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = helm_merge(merged[key], value)
        else:
            merged[key] = copy.deepcopy(value)
    return merged


@pytest.fixture(scope="module")
def config():
    return yaml.safe_load((KUBERNETES / "config.yaml").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def values(config):
    defaults = yaml.safe_load((CHART / "values.yaml").read_text(encoding="utf-8"))
    return helm_merge(defaults, config)


@pytest.fixture(scope="module")
def validator():
    schema = json.loads((CHART / "values.schema.json").read_text(encoding="utf-8"))
    Draft7Validator.check_schema(schema)
    return Draft7Validator(schema)


def errors_of(validator, values):
    return [f"{'.'.join(map(str, error.absolute_path))}: {error.message}"
            for error in validator.iter_errors(values)]


def test_the_config_over_the_chart_defaults_validates_against_the_chart_schema(values,
                                                                             validator):
    assert errors_of(validator, values) == []


@pytest.mark.parametrize("mistake", [("singleuser", "memroy", {"limit": "2G"}),
                                     ("singleuser", "networkPolicy", {"egres": []}),
                                     ("cull", "timeout", "an hour")])
def test_the_schema_check_catches_a_mistake(config, values, validator, mistake):
    """The control: a misspelt key or a wrong type is an error of this very check."""
    section, key, wrong = mistake
    broken = helm_merge(values, {section: {key: wrong}})
    assert errors_of(validator, broken) != []


def test_the_chart_files_are_the_pinned_charts_own():
    assert (CHART / "LICENSE").read_text(encoding="utf-8").startswith("BSD 3-Clause License")
    if not SHARED_CHART.is_dir():
        pytest.skip(f"{SHARED_CHART}: the chart's source is not here to compare with")
    source = SHARED_CHART / "jupyterhub"
    assert (CHART / "values.yaml").read_bytes() == (source / "values.yaml").read_bytes()
    assert (CHART / "LICENSE").read_bytes() == (SHARED_CHART / "LICENSE").read_bytes()

    def without_descriptions(node, parent=""):
        if isinstance(node, dict):
            return {key: without_descriptions(value, key) for key, value in node.items()
                    if not (key == "description" and parent != "properties")}
        if isinstance(node, list):
            return [without_descriptions(item, parent) for item in node]
        return node

    schema = yaml.safe_load((source / "values.schema.yaml").read_text(encoding="utf-8"))
    packaged = json.loads((CHART / "values.schema.json").read_text(encoding="utf-8"))
    assert packaged == without_descriptions(schema)


def helm_commands():
    """Every ``helm install``/``helm upgrade`` the project tells someone to type."""
    commands = []
    for path in [KUBERNETES / "config.yaml", KUBERNETES / "workshop-data.yaml",
                 ROOT / "README.md"]:
        text = path.read_text(encoding="utf-8").replace("\\\n", " ")
        commands += [(path.name, line) for line in text.splitlines()
                     if re.search(r"\bhelm (upgrade|install)\b", line)]
    return commands


def test_every_helm_command_pins_the_checked_chart_version():
    commands = helm_commands()
    assert commands, "no helm command found in config.yaml or the README"
    for name, line in commands:
        assert f"--version {CHART_VERSION}" in line, f"{name}: {line.strip()}"
    assert sorted(path.name for path in KUBERNETES.glob("chart-*")) == [CHART.name]


def test_the_generated_blocks_are_what_the_one_source_makes():
    text = (KUBERNETES / "config.yaml").read_text(encoding="utf-8")
    assert generator.generated(text) == text, "run: python hub/kubernetes/generate.py"


def test_the_generator_follows_a_change_of_the_source(monkeypatch):
    """The control: a setting changed in hub_settings.py makes config.yaml stale."""
    text = (KUBERNETES / "config.yaml").read_text(encoding="utf-8")
    monkeypatch.setattr(settings, "POD_ARGS", settings.POD_ARGS + ("--ServerApp.x=1",))
    monkeypatch.setattr(settings, "SERVER_IDLE_TIMEOUT_S", 1800)
    fresh = generator.generated(text)
    assert '"--ServerApp.x=1",' in fresh and "timeout: 1800" in fresh and fresh != text


def extra_config_args(values):
    """What the hub's extraConfig snippets set ``c.KubeSpawner.args`` to, run as the chart's
    hub runs them (with a traitlets Config as ``c``)."""
    c = Config()
    for name, snippet in sorted(values["hub"]["extraConfig"].items()):
        exec(compile(snippet, f"hub.extraConfig.{name}", "exec"), {"c": c})   # noqa: S102
    return list(c.KubeSpawner.args)


def test_culling_on_kubernetes_is_the_one_machines(values):
    args = extra_config_args(values)
    assert args == list(settings.POD_ARGS)
    assert set(settings.CULL_ARGS) <= set(args)
    assert set(settings.CULL_ARGS) <= set(settings.ONE_MACHINE_ARGS)
    assert values["cull"]["timeout"] == settings.SERVER_IDLE_TIMEOUT_S
    assert f"--ServerApp.shutdown_no_activity_timeout={settings.SERVER_IDLE_TIMEOUT_S}" in args


def test_the_one_machine_hub_reads_the_one_source():
    """jupyterhub_config.py takes its arguments from hub_settings (tests/test_hub_warm.py
    sees them on a real server's command line) and types none of them itself."""
    text = (HUB / "jupyterhub_config.py").read_text(encoding="utf-8")
    assert "hub_settings.ONE_MACHINE_ARGS" in text
    for argument in settings.ONE_MACHINE_ARGS:
        assert argument.split("=")[0] not in text, argument
    install = (HUB / "install.sh").read_text(encoding="utf-8")
    assert '"$HUB/hub_settings.py"' in install and '"$HUB/overrides.json"' in install


def test_kernels_in_a_pod_use_tcp_off_the_home_volume(values):
    args = extra_config_args(values)
    assert not [a for a in args if "transport" in a and not a.endswith("=tcp")]
    assert "--KernelManager.transport=ipc" in settings.ONE_MACHINE_ARGS    # one machine only
    dockerfile = (HUB / "Dockerfile").read_text(encoding="utf-8")
    runtime = re.search(r"JUPYTER_RUNTIME_DIR=(\S+)", dockerfile)
    assert runtime, "the Dockerfile sets no JUPYTER_RUNTIME_DIR"
    home = values["singleuser"]["storage"]["homeMountPath"]
    assert not runtime[1].startswith(home.rstrip("/") + "/"), runtime[1]


def test_jupyterlab_overrides_are_one_file_naming_real_settings():
    overrides = settings.lab_overrides()
    dockerfile = (HUB / "Dockerfile").read_text(encoding="utf-8")
    assert re.search(r"^COPY --from=hub overrides\.json "
                     r"/usr/local/share/jupyter/lab/settings/overrides\.json$", dockerfile,
                     re.MULTILINE)
    for plugin in overrides:            # not re-typed: no setting's name in the Dockerfile
        for name in overrides[plugin]:
            assert name not in dockerfile, name
    assert "--build-context hub=hub" in dockerfile
    # Each override names a setting of JupyterLab's own schemas, with a value of its type.
    schemas = Path(sys.prefix) / "share" / "jupyter" / "lab" / "schemas"
    if not schemas.is_dir():
        pytest.skip(f"{schemas}: JupyterLab's settings schemas are not installed here")
    for plugin, chosen in overrides.items():
        package, name = plugin.split(":")
        schema = json.loads((schemas / package / f"{name}.json").read_text(encoding="utf-8"))
        properties = schema["properties"]
        assert set(chosen) <= set(properties), plugin
        errors = list(Draft7Validator({"type": "object", "properties": properties,
                                       "definitions": schema.get("definitions", {})}
                                      ).iter_errors(chosen))
        assert errors == [], (plugin, [error.message for error in errors])
    assert overrides["@jupyterlab/notebook-extension:tracker"]["kernelShutdown"] is True


def test_the_network_policy_lets_the_pods_reach_the_git_host(values, validator):
    policy = values["singleuser"]["networkPolicy"]
    assert policy["enabled"] is True
    repo = urlsplit(parse_qs(urlsplit(values["singleuser"]["defaultUrl"]).query)["repo"][0])
    port = repo.port or {"https": 443, "http": 80}[repo.scheme]
    rules = [rule for rule in policy["egress"]
             if any(p.get("port") == port and p.get("protocol", "TCP") == "TCP"
                    for p in rule.get("ports", []))]
    assert rules, f"no egress rule for the git host's port {port}"
    blocks = [peer["ipBlock"]["cidr"] for rule in rules for peer in rule["to"]
              if "ipBlock" in peer]
    assert blocks, "the rule names no address range"
    for cidr in blocks:
        network = ipaddress.ip_network(cidr)
        # A private range: exactly what the chart's default (privateIPs: false) blocks.
        assert network.is_private, cidr
    assert policy["egressAllowRules"]["privateIPs"] is False   # that host only, not the campus


def test_the_data_claim_is_made_by_a_manifest_of_the_repository(values):
    documents = [doc for doc in yaml.safe_load_all(
        (KUBERNETES / "workshop-data.yaml").read_text(encoding="utf-8")) if doc]
    storage = values["singleuser"]["storage"]
    (volume,) = [v for v in storage["extraVolumes"] if "persistentVolumeClaim" in v]
    claim_name = volume["persistentVolumeClaim"]["claimName"]
    assert volume["persistentVolumeClaim"]["readOnly"] is True
    claims = [d for d in documents if d["kind"] == "PersistentVolumeClaim"
              and d["metadata"]["name"] == claim_name]
    assert len(claims) == 1, f"no manifest makes the claim {claim_name!r}"
    claim = claims[0]
    assert claim["apiVersion"] == "v1" and claim["spec"]["accessModes"] == ["ReadOnlyMany"]
    bound = [d for d in documents if d["kind"] == "PersistentVolume"
             and d["metadata"]["name"] == claim["spec"].get("volumeName")]
    assert len(bound) == 1 and "ReadOnlyMany" in bound[0]["spec"]["accessModes"]
    assert bound[0]["spec"]["storageClassName"] == claim["spec"]["storageClassName"]
    (mount,) = [m for m in storage["extraVolumeMounts"] if m["name"] == volume["name"]]
    assert mount["readOnly"] is True
    assert values["singleuser"]["extraEnv"]["WORKSHOP_DATA"] == mount["mountPath"]
