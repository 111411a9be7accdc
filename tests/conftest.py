"""Shared test fixtures, and the check that keeps the ``reference`` marker honest.

A test that reads ``../shared/reference`` (through the ``reference`` fixture, directly or through another
fixture) must say so with ``@pytest.mark.reference`` (or ``pytest.param(..., marks=pytest.mark.reference)``
for one parameter), so that ``-m "not reference"`` selects exactly the tests that run without it. The marker
is not added automatically: it is checked, so what the source says is what runs.

- At collection: a test whose fixtures include ``reference`` but that has no ``reference`` marker is a usage
  error naming the test (nothing runs).
- At run time: a test that got the ``reference`` fixture dynamically (``request.getfixturevalue``, which the
  collection cannot see) without the marker fails at teardown.
"""

from __future__ import annotations

import pytest

from shoulder_drake.paths import reference_dir

REFERENCE_FIXTURE = "reference"
REFERENCE_MARKER = "reference"


@pytest.fixture(scope="session")
def reference():
    """The reference data folder; skips the test where it is absent (mark the test ``reference``)."""
    path = reference_dir()
    if path is None:
        pytest.skip("../shared/reference is absent (set SHOULDER_DRAKE_REFERENCE to point at it)")
    return path


def unmarked_reference_users(items) -> list[str]:
    """Node ids of the collected tests that use the ``reference`` fixture but lack the ``reference`` marker."""
    return [item.nodeid for item in items
            if REFERENCE_FIXTURE in getattr(item, "fixturenames", ())
            and item.get_closest_marker(REFERENCE_MARKER) is None]


def pytest_collection_modifyitems(config, items):
    unmarked = unmarked_reference_users(items)
    if unmarked:
        raise pytest.UsageError(
            f"{len(unmarked)} test(s) use the '{REFERENCE_FIXTURE}' fixture (../shared/reference) without "
            f"@pytest.mark.{REFERENCE_MARKER}; mark them:\n  " + "\n  ".join(unmarked))


@pytest.fixture(autouse=True)
def _reference_marker_is_honest(request):
    """Fails a test that obtained the ``reference`` fixture at run time without carrying the marker."""
    yield
    if REFERENCE_FIXTURE in request.fixturenames and request.node.get_closest_marker(REFERENCE_MARKER) is None:
        pytest.fail(f"{request.node.nodeid} used the '{REFERENCE_FIXTURE}' fixture (../shared/reference) without "
                    f"@pytest.mark.{REFERENCE_MARKER}", pytrace=False)


@pytest.fixture(scope="session")
def short_intact_run(tmp_path_factory):
    """One short ``intact`` run at the test mesh (raise to 60° in 0.4 s): its scenario folder, with every file
    a run writes (the log, the OpenSim files, the replay data)."""
    from shoulder_drake.study.runner import run_scenario
    from shoulder_drake.study.scenario import Scenario

    out = tmp_path_factory.mktemp("short-run")
    scenario = Scenario.from_name("intact", resolution="test", raise_duration_s=0.4, peak_flexion_deg=60.0,
                                  hold_before_s=0.05)
    result = run_scenario(scenario, out)
    assert result.status == "ok", result.error
    return out / "intact"
