"""The outside hosts of the test run (OMSimulator, fmusim), as a pytest plugin.

A test that needs one carries ``@pytest.mark.host("omsimulator")`` (or ``"fmusim"``) and gets
the program from :func:`host_program`, which skips it, with the reason, when the host's variable
(``FLEXCOSIM_OMSIMULATOR``, ``FLEXCOSIM_FMUSIM``) is unset: a user's clone has no such tools.
When the variable is set, the run was given the host and must exercise it, so the session fails,
with one line naming the host and why, if the program does not run (``--version``) or if any
test needing it is skipped (docs/hosting.md#omsimulator). ``.ci/run`` sets both where the
prebuilt tools are. tests/conftest.py registers this module; the plugin's own tests run it alone
(``-p outside_hosts``).
"""

from __future__ import annotations

import os
import subprocess
from collections.abc import Generator

import pytest

#: host (the marker's argument) -> the environment variable naming its program
OUTSIDE_HOSTS = {"omsimulator": "FLEXCOSIM_OMSIMULATOR", "fmusim": "FLEXCOSIM_FMUSIM"}

_PROBLEMS = pytest.StashKey[dict[str, str]]()


def host_program(host: str) -> str:
    """The program of ``host`` named by its variable; the test is skipped when it is unset."""
    variable = OUTSIDE_HOSTS[host]
    program = os.environ.get(variable, "")
    if not program:
        pytest.skip(f"{variable} is not set: the {host} tests need that host's program "
                    "(.ci/run sets it where the prebuilt tools are; docs/hosting.md)")
    return program


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "host(name): the test needs the outside host `name` "
                            f"({', '.join(OUTSIDE_HOSTS)}); a skip is a failure when it is given")
    config.stash[_PROBLEMS] = {}


def _given_host(item: pytest.Item) -> str | None:
    """The host ``item`` needs, when the run was given it (its variable is set)."""
    marker = item.get_closest_marker("host")
    if marker is None:
        return None
    host = marker.args[0]
    if host not in OUTSIDE_HOSTS:
        raise pytest.UsageError(f"{item.nodeid}: host '{host}' is not one of {sorted(OUTSIDE_HOSTS)}")
    return host if os.environ.get(OUTSIDE_HOSTS[host]) else None


def _why_not_running(variable: str) -> str | None:
    """None if the program of ``variable`` answers ``--version`` with status 0, else why not."""
    program = os.environ[variable]
    try:
        done = subprocess.run([program, "--version"], capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.SubprocessError) as error:
        return f"{variable}={program} does not run: {error}"
    if done.returncode != 0:
        lines = (done.stderr or done.stdout).strip().splitlines()
        return (f"{variable}={program} does not run: exit status {done.returncode}"
                + (f": {lines[-1]}" if lines else ""))
    return None


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Try once each given host that a collected test needs."""
    for host in sorted({h for item in items if (h := _given_host(item))}):
        problem = _why_not_running(OUTSIDE_HOSTS[host])
        if problem:
            config.stash[_PROBLEMS][host] = problem


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> Generator[None]:
    """Record the first skip of a test that needs a given host (an expected failure is no skip)."""
    outcome = yield
    report = outcome.get_result()
    host = _given_host(item)
    if host is None or not report.skipped or hasattr(report, "wasxfail"):
        return
    problems = item.config.stash[_PROBLEMS]
    if host not in problems:
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        problems[host] = (f"{OUTSIDE_HOSTS[host]} was given but {item.nodeid} was skipped "
                          f"({reason.removeprefix('Skipped: ')})")


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """A given host that did not run, or whose test was skipped, fails the session."""
    if session.config.stash.get(_PROBLEMS, {}) and session.exitstatus in (
            pytest.ExitCode.OK, pytest.ExitCode.NO_TESTS_COLLECTED):
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    for host, problem in sorted(terminalreporter.config.stash.get(_PROBLEMS, {}).items()):
        terminalreporter.write_line(f"error: outside host {host}: {problem}", red=True, bold=True)
