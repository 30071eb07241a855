"""robosuite backend (``pip install 'mortar-bench[robosuite]'``)."""
import logging

# robosuite logs at INFO and warns about optional packages and its private macros file on
# import; a CLI user needs none of it, and its errors still come through
logging.getLogger("robosuite_logs").addFilter(lambda record: record.levelno >= logging.ERROR)

from mortar_bench.backends.robosuite.backend import RobosuiteBackend  # noqa: E402

__all__ = ["RobosuiteBackend"]
