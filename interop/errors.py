"""The error a user meets when a peer file cannot be read or written."""

from __future__ import annotations

from cases.runfolder import RunFolderError


class PeerFileError(RunFolderError):
    """A peer code's file that is truncated, foreign or inconsistent; one-line message.

    It is a :class:`cases.runfolder.RunFolderError`, so the command line reports
    it as a user error (exit status 2, one line on stderr).
    """


def expected(path, what: str, found: str) -> PeerFileError:
    """``PeerFileError("PATH: expected WHAT, found FOUND")``."""
    return PeerFileError(f"{path}: expected {what}, found {found}")
