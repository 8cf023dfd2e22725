"""Sessions: tests, boundscheck, lint, typecheck and docs (the CI gate), bench, mutants; lock,
tests_latest, tests_lowest and fresh for the reproducible set-up.

Every gate session installs from uv.lock (``uv sync --locked``): the same versions, with their
hashes, on every machine and every day; ``nox -s lock`` refreshes the lock, ``tests_latest`` and
``tests_lowest`` run the suite unlocked against the newest and the lowest allowed versions."""

import shutil
import sys
from pathlib import Path

import nox

nox.options.sessions = ["tests", "boundscheck", "lint", "typecheck", "docs"]
nox.options.reuse_existing_virtualenvs = True
nox.options.default_venv_backend = "uv"


def sync(session: nox.Session, *selection: str) -> None:
    """Install the locked versions of the project and ``selection`` (``--extra X``,
    ``--group Y``, ``--no-install-project``) into the session's venv, and nothing else."""
    session.run_install(
        "uv", "sync", "--locked", "--no-default-groups", *selection,
        env={"UV_PROJECT_ENVIRONMENT": session.virtualenv.location},
    )  # fmt: skip


def sync_compiled(session: nox.Session, *selection: str) -> None:
    """:func:`sync` with every installed module and the project's own compiled to bytecode.

    The suite starts a few hundred ``slcli`` processes. Where the environment forbids Python to
    write its bytecode cache (PYTHONDONTWRITEBYTECODE=1, common in containers and CI images),
    each of them would compile numpy, scipy, numba, Hydra and matplotlib from source again:
    4.2 s for a rejected ``slcli run`` against 2.1 s with the bytecode there, measured on the
    2-core machine. Compiling once at install costs ~25 s."""
    sync(session, *selection, "--compile-bytecode")
    session.run("python", "-m", "compileall", "-q", "-j", "0", "slcli", "hydra_plugins", "tests")


#: pytest-xdist: one worker per core, an idle worker takes queued tests from a busy one (the
#: slow subprocess tests would otherwise end on one worker). ``-- -n 0`` runs in one process.
PARALLEL = ["-n", "auto", "--dist", "worksteal"]


@nox.session
def tests(session: nox.Session) -> None:
    """All tests, the slow report scenarios too (skip them: nox -s tests -- -m 'not slow')."""
    sync_compiled(session, "--extra", "test")
    fresh_numba_cache(session)
    session.run("pytest", "-q", *PARALLEL, *session.posargs)


@nox.session
def tests_latest(session: nox.Session) -> None:
    """The suite against the newest versions the registry serves today, unlocked: drift shows
    here before a ``nox -s lock`` takes it into the gate."""
    session.install("--upgrade", "--resolution", "highest", "-e", ".[test]")
    fresh_numba_cache(session)
    session.run("pytest", "-q", *PARALLEL, *session.posargs)


#: Dependencies with compiled code (direct or transitive).
COMPILED_PACKAGES = [
    "numpy", "scipy", "pandas", "matplotlib", "contourpy", "kiwisolver", "pillow", "numba",
    "llvmlite", "piqp", "zstandard", "lz4", "protobuf", "pyyaml", "rasterio",
]  # fmt: skip


@nox.session(python="3.11")
def tests_lowest(session: nox.Session) -> None:
    """The suite against the lowest versions pyproject allows for slcli's direct dependencies
    (what ``pip install slcli`` may give a library user with older packages). The compiled
    packages come as wheels: the oldest releases of some have none for Python 3.11 and do not
    build from source with today's build tools, so pip would not pick them either."""
    wheels_only = [arg for name in COMPILED_PACKAGES for arg in ("--only-binary", name)]
    session.install("--resolution", "lowest-direct", *wheels_only, "-e", ".[test]")
    fresh_numba_cache(session)
    session.run("pytest", "-q", *PARALLEL, *session.posargs)


@nox.session(venv_backend="none")
def lock(session: nox.Session) -> None:
    """Refresh uv.lock to the newest versions pyproject allows (commit it after ``nox``)."""
    session.run("uv", "lock", "--upgrade", *session.posargs)


@nox.session(venv_backend="none")
def fresh(session: nox.Session) -> None:
    """Clone the committed tree into a temporary folder and run the README's two quick-start
    blocks there literally, in a new venv, each timed (tools/fresh.py)."""
    session.run(sys.executable, "tools/fresh.py", *session.posargs)


def fresh_numba_cache(session: nox.Session) -> None:
    """An empty NUMBA_CACHE_DIR of the session's own: numba's cache=True keys a function on its
    own file only, so a warm cache can hold machine code built from an older version of a helper
    inlined from another file (docs/developer/testing.md)."""
    cache = Path(session.create_tmp()) / "numba-cache"
    shutil.rmtree(cache, ignore_errors=True)
    session.env["NUMBA_CACHE_DIR"] = str(cache)


#: The tests that drive the compiled kernel: physics, control, the loop's log, and CLI runs of
#: every scenario (their subprocesses inherit the environment, so they are bounds-checked too).
COMPILED_CODE_TESTS = [
    "tests/model",
    "tests/control",
    "tests/sim",
    "tests/app/test_cli.py::test_run_each_scenario_writes_complete_outputs",
    "tests/app/test_shipped_configs.py",  # every plugin variant and scenario, in-process
    "tests/app/test_status_matrix.py::test_status_row",  # every way a run ends
    "tests/app/test_cli.py::test_mcap_log_has_expected_channels_counts_and_config",
]


@nox.session
def boundscheck(session: nox.Session) -> None:
    """The compiled-code tests with numba's bounds checks on (an out-of-range index raises
    IndexError instead of corrupting memory), JIT-compiled afresh into their own cache: code
    cached without the checks would be reused otherwise. The slow report run is left out."""
    sync_compiled(session, "--extra", "test")
    cache = Path(session.create_tmp()) / "numba-boundscheck"
    shutil.rmtree(cache, ignore_errors=True)
    env = {"NUMBA_BOUNDSCHECK": "1", "NUMBA_CACHE_DIR": str(cache)}
    session.run(
        "pytest", "-q", *PARALLEL, "-m", "not slow", *COMPILED_CODE_TESTS, *session.posargs,
        env=env,
    )  # fmt: skip


@nox.session
def lint(session: nox.Session) -> None:
    """ruff, and the import contracts of pyproject.toml (layers; Hydra only in config and app)."""
    sync(session, "--group", "lint")
    session.run("ruff", "check", ".")
    session.run("ruff", "format", "--check", ".")
    session.run("lint-imports")


@nox.session
def typecheck(session: nox.Session) -> None:
    sync(session, "--group", "typecheck")
    session.run("mypy")


@nox.session
def docs(session: nox.Session) -> None:
    """The docs site (mkdocs.yml), strict: a broken link, a missing page or a reference page
    that cannot be generated from the code (docs/hooks.py) fails. Offline: no plugin fetches.
    ``-- serve`` previews it instead."""
    sync(session, "--group", "docs")
    env = {"NO_MKDOCS_2_WARNING": "1"}
    if session.posargs[:1] == ["serve"]:
        session.run("mkdocs", "serve", *session.posargs[1:], env=env)
        return
    site = Path(session.create_tmp()) / "site"
    session.run("mkdocs", "build", "--strict", "--site-dir", str(site), *session.posargs, env=env)


@nox.session
def bench(session: nox.Session) -> None:
    """The scaling grid, then the whole-process targets (a run, a sweep, the first run; pass
    ``-- --udaan PATH`` for the peer comparison), with a numba cache of the session's own."""
    sync(session)
    fresh_numba_cache(session)
    session.run("python", "benchmarks/run_benchmarks.py")
    session.run("python", "benchmarks/whole_process.py", *session.posargs)


@nox.session
def mutants(session: nox.Session) -> None:
    """Mutation score of the suite: curated one-line bugs (tools/mutants.py), each with only the
    tests that could kill it and a numba cache without anything the edit reaches. About an hour on
    two busy cores: run it sparingly (``-- --only NAME,...`` for a few)."""
    sync(session, "--extra", "test")
    session.run("python", "tools/mutants.py", *session.posargs)
