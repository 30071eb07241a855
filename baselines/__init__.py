"""Repairers compared with MORTAR: the SafeExp safety layer and derivative-free optimisers
solving MORTAR's own repair problem (registered by name in :mod:`mortar_bench.repairers`)."""
