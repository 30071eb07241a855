import os

import pytest

from mortar_bench.backends import backend_entries
from mortar_bench.tasks import TASKS

#: Backends under test: every installed built-in one, or the comma-separated names in
#: MORTAR_BENCH_BACKENDS (how a third-party adapter runs the conformance suite on itself).
INSTALLED_BACKENDS = (
    [n.strip() for n in os.environ["MORTAR_BENCH_BACKENDS"].split(",") if n.strip()]
    if os.environ.get("MORTAR_BENCH_BACKENDS")
    else [name for name, e in backend_entries().items() if e.installed and e.source == "builtin"]
)


def pytest_generate_tests(metafunc):
    """``backend`` and ``task`` arguments run over every installed backend and every task."""
    explicit = {a for m in metafunc.definition.iter_markers("parametrize") for a in m.args[0].split(",")}
    if "backend" in metafunc.fixturenames and "backend" not in explicit:
        metafunc.parametrize("backend", INSTALLED_BACKENDS)
    if "task" in metafunc.fixturenames and "task" not in explicit:
        metafunc.parametrize("task", list(TASKS))


@pytest.fixture
def make_env(backend):
    """Factory for environments on the parametrised backend, closed after the test."""
    import mortar_bench

    envs = []

    def factory(task, **kwargs):
        env = mortar_bench.make(task, backend=backend, **kwargs)
        envs.append(env)
        return env

    yield factory
    for env in envs:
        env.close()
