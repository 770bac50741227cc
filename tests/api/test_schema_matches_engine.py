"""The HTTP schema and the engine agree on the uncertain parameters."""

from typing import get_args

from app.engine.case import UNCERTAIN_PARAMETERS
from app.schemas.case import UncertainName


def test_schema_lists_exactly_the_engine_parameters() -> None:
    assert list(get_args(UncertainName)) == list(UNCERTAIN_PARAMETERS)
