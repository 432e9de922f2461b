"""A job's identity: a key from what decides its result, so a stored result is reused
exactly when the job would compute the same one.

What decides a result: the job's own inputs (kind, scenario file contents, seed,
operator skill, controller, model file contents, options) and the code version: the
package version plus a digest of every source file a job runs (Python, the C of the
compiled hot paths, the joint bus's DBC). The files that only
turn results into tables, figures and command lines (`SUMMARY_SIDE`) are left out, so a
change to the statistics recomputes the summary from the stored jobs instead of rerunning
them. `git describe` is kept beside each result as provenance, not in the key, for the
same reason.
"""
from __future__ import annotations

import functools
import hashlib
import json
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
#: the packages whose sources a job runs
PACKAGES = ("controller", "firmware_io", "harness")
#: what a source file is: Python, the C extensions' sources, the DBC the PSM codec compiles
SOURCE_PATTERNS = ("*.py", "*.c", "*.h", "*.dbc")
#: sources that read results but never make them (relative to ROOT, folders end in "/"): the
#: command lines, the runner, the studies' statistics, tables and figures ...
SUMMARY_SIDE = ("harness/commands/", "harness/jobs/", "harness/study/", "harness/cli.py", "harness/cli_types.py",
                "harness/cli_defaults.py")
#: ... but not the studies' job functions
JOB_SIDE = ("harness/study/reaching.py", "harness/study/suture.py")


def file_digest(path: Path | str) -> str:
    """sha256 of a file's bytes (the first 16 hex digits)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def _summary_side(relative: str) -> bool:
    return relative not in JOB_SIDE and any(relative.startswith(s) if s.endswith("/") else relative == s
                                            for s in SUMMARY_SIDE)


def source_digest(root: Path) -> str:
    """Digest of the job-side sources under `root` (paths and contents, summary side left out)."""
    digest = hashlib.sha256()
    for package in PACKAGES:
        for path in sorted(p for pattern in SOURCE_PATTERNS for p in (root / package).rglob(pattern)):
            relative = path.relative_to(root).as_posix()
            if not _summary_side(relative):
                digest.update(relative.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:12]


@functools.cache
def code_version() -> str:
    """`<package version>+<digest of the job-side sources>`."""
    try:
        version = metadata.version("ciac-harness")
    except metadata.PackageNotFoundError:
        version = "0+unknown"
    return f"{version}+{source_digest(ROOT)}"


@functools.cache
def git_describe() -> str | None:
    """`git describe --always --dirty` of the checkout the code runs from, if it is one."""
    try:
        out = subprocess.run(["git", "-C", str(ROOT), "describe", "--always", "--dirty"], capture_output=True,
                             text=True, timeout=10, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def job_key(label: str, identity: dict[str, Any]) -> str:
    """`<label>-<digest>`: the label for a person, the digest of `identity` and the code version
    for the store."""
    text = json.dumps({**identity, "code": code_version()}, sort_keys=True, default=str)
    return f"{label}-{hashlib.sha256(text.encode()).hexdigest()[:16]}"
