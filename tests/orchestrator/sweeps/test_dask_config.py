"""The Dask settings for CPU-bound workers (orchestrator/sweeps/remote.py
``CPU_BOUND_DASK_CONFIG``): Dask reads them back from their environment variables, and the
cluster of ``--dask local`` runs its workers with them."""

from __future__ import annotations

import pytest

from uavform.orchestrator.sweeps.remote import CPU_BOUND_DASK_CONFIG, dask_environment

dask = pytest.importorskip("dask")
pytest.importorskip("distributed")


def test_dask_reads_the_environment_back_as_the_settings() -> None:
    env = dask_environment(CPU_BOUND_DASK_CONFIG)
    assert env["DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED"] == "False"
    assert env["DASK_DISTRIBUTED__WORKER__MEMORY__MONITOR_INTERVAL"] == "1s"
    read = dask.config.collect_env(env)
    for key, value in CPU_BOUND_DASK_CONFIG.items():
        node = read
        for part in key.replace("-", "_").split("."):
            node = node[part]
        assert node == value, key
    with dask.config.set(read):
        assert all(dask.config.get(key) == value for key, value in CPU_BOUND_DASK_CONFIG.items())


def test_the_local_cluster_s_workers_run_with_the_settings() -> None:
    from uavform.orchestrator.sweeps.plan import _dask_client

    client, cluster = _dask_client("local", 1)
    try:
        seen = client.run(lambda: {key: dask.config.get(key) for key in CPU_BOUND_DASK_CONFIG})
        assert list(seen.values()) == [CPU_BOUND_DASK_CONFIG]
        assert dask.config.get("distributed.worker.profile.enabled") is True  # this process keeps Dask's defaults
    finally:
        client.close()
        cluster.close()


def test_the_documented_configuration_file_holds_the_settings() -> None:
    import re

    import yaml

    from tests import REPO

    text = (REPO / "docs" / "sweeps.md").read_text()
    block = re.search(r"```yaml\n# ~/.config/dask/cpu-bound-workers.yaml[^\n]*\n(.*?)```", text, re.S)
    assert block, "docs/sweeps.md: the Dask configuration file's block"
    with dask.config.set(yaml.safe_load(block.group(1))):
        assert {key: dask.config.get(key) for key in CPU_BOUND_DASK_CONFIG} == CPU_BOUND_DASK_CONFIG
    variables = " ".join(f"{k}={v}" for k, v in dask_environment(CPU_BOUND_DASK_CONFIG).items())
    assert all(pair in " ".join(text.split()) for pair in variables.split()), variables
