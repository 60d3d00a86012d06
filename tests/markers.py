"""Skip markers shared by the test modules (``from markers import needs_erd``)."""

import pytest

from pinwalk.errors import ModelError
from pinwalk.multibody import catalogue as robots

try:
    robots.erd_share_dir()
    HAVE_ERD = True
except ModelError:  # pragma: no cover - the project's venv has example-robot-data 6
    HAVE_ERD = False
needs_erd = pytest.mark.skipif(not HAVE_ERD, reason="example-robot-data is not installed")
