"""Controllers: anything callable ``obs -> action`` is a policy to mortar-bench."""
from mortar_bench.policies.base import Policy, RandomPolicy, make_policy
from mortar_bench.policies.scripted import ScriptedController

__all__ = ["Policy", "RandomPolicy", "ScriptedController", "make_policy"]
