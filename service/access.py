"""Who may do what with a job: read it, or manage it (share it, dismiss it), by its owner.

* **read** (its status, results, zarr store, NetCDF, plot; use it as an input or an overlay;
  a cached copy of its result): its owner, an admin, and anyone once it is shared (``PUT
  /jobs/{id}/sharing``) or when the service's ``job_visibility`` is ``lab``;
* **manage** (share, dismiss): its owner or an admin, never anyone else.

A job a user may not read is answered exactly as a job that does not exist (404 no-such-job),
so an id says nothing about whether its job is there. One that they may read but not manage
is answered 403 (they can see it is there). A job of no owner (from before owners) is every
admin's own. The user of a request is ``scope["user"]``, set by :mod:`service.auth`.
"""

from __future__ import annotations

from typing import Any

from fastapi import Request

from service.config import Settings
from service.ledger import Job
from service.users import LOCAL, User

__all__ = ["current_user", "can_read", "can_manage", "cache_reader", "list_scope", "OWNER_ME", "OWNER_ALL"]

#: ``GET /jobs?owner=``: the caller's own jobs (the default), or every job the caller may read.
OWNER_ME, OWNER_ALL = "me", "all"


def current_user(request: Request) -> User:
    """The user of ``request`` (:data:`~service.users.LOCAL` where nothing authenticates)."""
    user = request.scope.get("user")
    return user if isinstance(user, User) else LOCAL


def _lab(settings: Settings) -> bool:
    return settings.job_visibility == "lab"


def can_read(user: User, job: Job, settings: Settings) -> bool:
    return user.admin or job.owner == user.name or job.shared or _lab(settings)


def can_manage(user: User, job: Job) -> bool:
    return user.admin or job.owner == user.name


def cache_reader(user: User, settings: Settings) -> str | None:
    """Whose jobs a request of ``user`` may be served from (:meth:`service.ledger.Ledger.find_cached`'s
    ``reader``): None (any job) where ``user`` may read every job, else the user's own and shared ones."""
    return None if user.admin or _lab(settings) else user.name


def list_scope(user: User, settings: Settings, owner: str) -> dict[str, Any]:
    """The ledger filter (:meth:`service.ledger.Ledger.list`'s ``owner``, ``or_unowned``, ``reader``)
    of ``GET /jobs?owner=...``: ``me`` the caller's own jobs (an admin's include those of no
    owner), ``all`` every job the caller may read, a user name that user's jobs the caller may read."""
    everything = user.admin or _lab(settings)
    if owner == OWNER_ME:
        return {"owner": user.name, "or_unowned": user.admin, "reader": None}
    if owner == OWNER_ALL:
        return {"owner": None, "or_unowned": False, "reader": None if everything else user.name}
    return {"owner": owner, "or_unowned": False, "reader": None if everything else user.name}
