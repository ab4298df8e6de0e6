"""summary.json's whole schema: every producer's section, in the order of the file. The
table of docs/results.md is generated from it (`python -m sqs_cosim.bridge.summary_schema`),
and tests/test_summary_schema.py holds both the table and real runs of each mode to it."""

from __future__ import annotations

from ..cosim.link_impairment import LINK_IMPAIRMENT_SECTION
from ..cosim.navigation import NAVIGATION_SECTION
from ..cosim.observers import RECORDER_SECTION
from ..cosim.run_summary import (
    CONTROLLER_SECTION,
    EXPERIMENT_SECTION,
    IN_SYSTEM_SECTION,
    MODE_SECTION,
    PACING_SECTION,
    PLANT_SECTION,
    RUN_SECTION,
)
from ..cosim.summary_schema import Section, markdown
from .ardusub.summary import ARDUSUB_SECTION
from .launch_summary import LAUNCH_SECTION
from .link_summary import LINK_SECTION
from .sitl.summary import SITL_SECTION

SECTIONS: tuple[Section, ...] = (
    MODE_SECTION, RUN_SECTION, EXPERIMENT_SECTION, NAVIGATION_SECTION, LINK_IMPAIRMENT_SECTION, PLANT_SECTION,
    PACING_SECTION, RECORDER_SECTION, CONTROLLER_SECTION, IN_SYSTEM_SECTION, LINK_SECTION, ARDUSUB_SECTION, SITL_SECTION, LAUNCH_SECTION,
)


def table() -> str:
    """The Markdown table of every key (docs/results.md)."""
    return markdown(SECTIONS)


if __name__ == "__main__":
    print(table(), end="")
