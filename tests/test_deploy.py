"""The Kubernetes manifests (deploy/kubernetes/) against the Kubernetes schemas
(kubernetes-validate, strict: no unknown fields), the restricted profile the Deployment must
keep, its replicas on one shared PostgreSQL job store; the Dockerfile's promises that need no
Docker to check."""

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


def manifest(kind: str, name: str) -> dict:
    (doc,) = [d for d in documents() if d["kind"] == kind and d["metadata"]["name"] == name]
    return doc


def test_the_kinds_are_there():
    assert sorted((d["kind"], d["metadata"]["name"]) for d in documents()) == [
        ("Deployment", "tandem"),
        ("HorizontalPodAutoscaler", "tandem"),
        ("Secret", "tandem-jobs-db"),
        ("Secret", "tandem-postgres"),
        ("Service", "tandem"),
        ("Service", "tandem-postgres"),
        ("StatefulSet", "tandem-postgres"),
    ]


def test_the_deployment_keeps_the_restricted_profile():
    pod = manifest("Deployment", "tandem")["spec"]["template"]["spec"]
    assert pod["securityContext"]["runAsNonRoot"] is True
    assert pod["securityContext"]["runAsUser"] == 10001
    assert pod["securityContext"]["seccompProfile"] == {"type": "RuntimeDefault"}
    (container,) = pod["containers"]
    security = container["securityContext"]
    assert security["readOnlyRootFilesystem"] is True
    assert security["allowPrivilegeEscalation"] is False
    assert security["capabilities"] == {"drop": ["ALL"]} and security["runAsUser"] == 10001
    assert container["livenessProbe"]["httpGet"]["path"] == "/healthz"
    assert container["readinessProbe"]["httpGet"]["path"] == "/readyz"
    assert {"requests", "limits"} <= set(container["resources"])
    tmp = next(v for v in pod["volumes"] if v["name"] == "tmp")
    assert tmp["emptyDir"]["medium"] == "Memory"
    assert {"name": "tmp", "mountPath": "/tmp"} in container["volumeMounts"]
    deadline = next(float(e["value"]) for e in container["env"] if e["name"] == "TANDEM_DEADLINE")
    assert pod["terminationGracePeriodSeconds"] > deadline + 2  # uvicorn's graceful shutdown fits


def test_the_replicas_share_one_postgresql_job_store():
    deployment = manifest("Deployment", "tandem")
    assert deployment["spec"]["replicas"] >= 2
    assert manifest("HorizontalPodAutoscaler", "tandem")["spec"]["minReplicas"] >= 2
    # Any pod answers for any job: nothing keeps a client on one pod, and no pod keeps jobs.
    assert "sessionAffinity" not in manifest("Service", "tandem")["spec"]
    pod = deployment["spec"]["template"]["spec"]
    assert [v["name"] for v in pod["volumes"]] == ["tmp"]
    (container,) = pod["containers"]
    (jobs_db,) = [e for e in container["env"] if e["name"] == "TANDEM_JOBS_DB"]
    assert set(jobs_db) == {"name", "valueFrom"}  # from the Secret, never inline
    ref = jobs_db["valueFrom"]["secretKeyRef"]
    assert not ref.get("optional", False)
    url = manifest("Secret", ref["name"])["stringData"][ref["key"]]
    assert url.startswith("postgresql+psycopg://")
    # ... the in-cluster PostgreSQL: its headless Service, its user, database and password.
    user_password, host_db = url.removeprefix("postgresql+psycopg://").split("@")
    user, password = user_password.split(":")
    host_port, database = host_db.split("/")
    assert host_port == "tandem-postgres:5432"
    service = manifest("Service", "tandem-postgres")
    assert service["spec"]["clusterIP"] == "None" and service["spec"]["ports"][0]["port"] == 5432
    statefulset = manifest("StatefulSet", "tandem-postgres")
    assert statefulset["spec"]["serviceName"] == "tandem-postgres"
    selector = statefulset["spec"]["selector"]["matchLabels"]
    assert (
        service["spec"]["selector"]
        == selector
        == statefulset["spec"]["template"]["metadata"]["labels"]
    )
    (db,) = statefulset["spec"]["template"]["spec"]["containers"]
    env = {e["name"]: e for e in db["env"]}
    assert env["POSTGRES_USER"]["value"] == user and env["POSTGRES_DB"]["value"] == database
    secret_ref = env["POSTGRES_PASSWORD"]["valueFrom"]["secretKeyRef"]
    assert manifest("Secret", secret_ref["name"])["stringData"][secret_ref["key"]] == password


def test_the_postgresql_keeps_its_data_and_says_when_it_is_ready():
    statefulset = manifest("StatefulSet", "tandem-postgres")
    (claim,) = statefulset["spec"]["volumeClaimTemplates"]
    pod = statefulset["spec"]["template"]["spec"]
    assert pod["securityContext"]["runAsNonRoot"] is True
    (db,) = pod["containers"]
    assert db["image"].startswith("postgres:")
    assert {"name": claim["metadata"]["name"], "mountPath": "/var/lib/postgresql/data"} in db[
        "volumeMounts"
    ]
    pgdata = next(e["value"] for e in db["env"] if e["name"] == "PGDATA")
    assert pgdata.startswith("/var/lib/postgresql/data/")  # a directory below the volume's root
    for probe in ("startupProbe", "readinessProbe", "livenessProbe"):
        assert db[probe]["exec"]["command"][0] == "pg_isready", probe
    assert {"requests", "limits"} <= set(db["resources"])


def test_the_dockerfile_runs_numeric_non_root_with_an_exec_healthcheck_and_keeps_no_ca():
    text = (ROOT / "Dockerfile").read_text()
    final = text.split("\nFROM ")[-1]  # the stage that becomes the image
    assert re.search(r"^USER 10001(:10001)?$", final, re.M)
    assert re.search(r'^HEALTHCHECK .*\n\s+CMD \["', final, re.M)
    assert "ca" not in re.findall(r"^COPY (?!--from)(\S+)", final, re.M)
    assert "COPY docker/ca" not in final
    assert "NUMBA_CACHE_LOCATOR_CLASSES=service.numba_cache.ReadOnlyCacheLocator" in final
