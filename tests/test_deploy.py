"""The Kubernetes manifests (deploy/kubernetes/) against the Kubernetes schemas
(kubernetes-validate, strict: no unknown fields), and the restricted profile the Deployment
must keep; the Dockerfile's promises that need no Docker to check."""

from __future__ import annotations

import re
from pathlib import Path

import kubernetes_validate
import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
MANIFESTS = sorted((ROOT / "deploy" / "kubernetes").glob("*.yaml"))


def documents() -> list[dict]:
    return [doc for path in MANIFESTS for doc in yaml.safe_load_all(path.read_text()) if doc]


@pytest.mark.parametrize("doc", documents(), ids=lambda d: f"{d['kind']}/{d['metadata']['name']}")
def test_manifest_is_valid_kubernetes(doc):
    kubernetes_validate.validate(doc, kubernetes_validate.latest_version(), strict=True)


def test_the_kinds_are_there():
    assert sorted(d["kind"] for d in documents()) == ["Deployment", "HorizontalPodAutoscaler", "Service"]


def test_the_deployment_keeps_the_restricted_profile():
    deployment = next(d for d in documents() if d["kind"] == "Deployment")
    pod = deployment["spec"]["template"]["spec"]
    assert pod["securityContext"]["runAsNonRoot"] is True and pod["securityContext"]["runAsUser"] == 10001
    assert pod["securityContext"]["seccompProfile"] == {"type": "RuntimeDefault"}
    (container,) = pod["containers"]
    security = container["securityContext"]
    assert security["readOnlyRootFilesystem"] is True and security["allowPrivilegeEscalation"] is False
    assert security["capabilities"] == {"drop": ["ALL"]} and security["runAsUser"] == 10001
    assert container["livenessProbe"]["httpGet"]["path"] == "/healthz"
    assert container["readinessProbe"]["httpGet"]["path"] == "/readyz"
    assert {"requests", "limits"} <= set(container["resources"])
    tmp = next(v for v in pod["volumes"] if v["name"] == "tmp")
    assert tmp["emptyDir"]["medium"] == "Memory"
    assert {"name": "tmp", "mountPath": "/tmp"} in container["volumeMounts"]
    deadline = next(float(e["value"]) for e in container["env"] if e["name"] == "TANDEM_DEADLINE")
    assert pod["terminationGracePeriodSeconds"] > deadline + 2  # uvicorn's graceful shutdown fits


def test_the_dockerfile_runs_numeric_non_root_with_an_exec_healthcheck_and_keeps_no_ca():
    text = (ROOT / "Dockerfile").read_text()
    final = text.split("\nFROM ")[-1]  # the stage that becomes the image
    assert re.search(r"^USER 10001(:10001)?$", final, re.M)
    assert re.search(r'^HEALTHCHECK .*\n\s+CMD \["', final, re.M)
    assert "ca" not in re.findall(r"^COPY (?!--from)(\S+)", final, re.M)
    assert "COPY docker/ca" not in final and "NUMBA_CACHE_LOCATOR_CLASSES=service.numba_cache.ReadOnlyCacheLocator" in final
