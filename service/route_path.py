"""A request's path inside the app, whatever prefix a reverse proxy serves it under.

Behind a proxy under a path prefix (``--root-path /rayduff``) uvicorn hands the app scopes whose
``path`` carries the prefix (``/rayduff/health``: the ASGI spec has ``path`` include
``root_path``), and Starlette's router strips it before it matches a route. A middleware that
decides by the path ahead of the router (the paths open without sign-in, the submissions the
rate limit counts) strips it the same way, or under a prefix it sees paths none of its rules name.
DESIGN CHOICE: our own few lines, not ``starlette._utils.get_route_path`` (private to Starlette).
"""

from __future__ import annotations

__all__ = ["route_path"]


def route_path(scope) -> str:
    """``scope``'s path less its ``root_path`` ("/jobs" for "/rayduff/jobs" under "/rayduff")."""
    path, root = scope.get("path", ""), scope.get("root_path", "")
    if root and path.startswith(root) and path[len(root):len(root) + 1] in ("", "/"):
        return path[len(root):] or "/"
    return path
