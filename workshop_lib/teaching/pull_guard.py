"""nbgitpuller on a class's servers, pulling only the class's workbook into its folder.

nbgitpuller pulls whatever repository a link names, into whatever folder it names: a link a
classmate sends (``/hub/user-redirect/git-pull?repo=<their repo>&targetpath=workbook/numpy``)
cloned their code into the victim's home, where the next kernel imported it (issue 34). On
the hub every server loads this extension instead of nbgitpuller's own (``hub_settings``):
the same handlers, nbgitpuller's code, behind one check of the link's arguments.

What it trusts: the server's environment alone, which the hub sets
(``$WORKBOOK_PULL_REPO``: the class's repository, exactly; ``$WORKBOOK_PULL_TARGET``: the
copy's folder in the home, exactly). Nothing of the link is trusted: a pull whose ``repo``
or ``targetpath`` differs, or that asks for a backup or a depth, is refused with one line
(403), before nbgitpuller reads the link; the legacy ``git-sync`` and ``interact`` links
redirect to the guarded ``git-pull``. Without the two variables every pull is refused.
"""

from __future__ import annotations

import os
from typing import Any

#: The class's repository (a file:// URL on one machine), as the hub's default URL names it.
REPO_ENV_VAR = "WORKBOOK_PULL_REPO"
#: The copy's folder inside the home, as the hub's default URL names it.
TARGET_ENV_VAR = "WORKBOOK_PULL_TARGET"
#: The arguments a class's pull may carry besides repo and targetpath (the page's own call
#: adds its _xsrf; a token may authenticate the API call).
ALLOWED_ARGUMENTS = {"repo", "targetpath", "targetPath", "branch", "urlpath", "urlPath",
                     "subpath", "subPath", "app", "_xsrf", "token"}


def refusal(arguments: dict[str, list[bytes]], environ: os._Environ | dict = os.environ
            ) -> str | None:
    """Why a pull with these query ``arguments`` is refused (one line), or None."""
    repo, target = environ.get(REPO_ENV_VAR), environ.get(TARGET_ENV_VAR)
    if not repo or not target:
        return (f"this server pulls no repository (${REPO_ENV_VAR} and ${TARGET_ENV_VAR} are "
                f"not set: only a class's hub sets them)")

    def one(*names: str) -> str | None:
        values = [value for name in names for value in arguments.get(name, [])]
        return values[0].decode("utf-8", "replace") if len(values) == 1 else None

    asked_repo, asked_target = one("repo"), one("targetpath", "targetPath")
    extra = sorted(set(arguments) - ALLOWED_ARGUMENTS)
    if asked_repo != repo or asked_target != target or extra:
        return (f"this server pulls only the class's workbook ({repo} into {target}/), with "
                f"no other option: the link asked for {asked_repo!r} into {asked_target!r}"
                + (f" with {', '.join(extra)}" if extra else ""))
    return None


def _guarded(handler_class: type) -> type:
    """``handler_class`` with the link's arguments checked before it reads them."""

    class Guarded(handler_class):
        def prepare(self) -> Any:
            refused = refusal(self.request.query_arguments)
            if refused is not None:
                self.log.warning("git-pull refused: %s", refused)
                self.set_status(403)
                self.set_header("Content-Type", "text/plain; charset=utf-8")
                self.finish(refused + "\n")
                return None
            return super().prepare()

    Guarded.__name__ = f"Guarded{handler_class.__name__}"
    return Guarded


def _jupyter_server_extension_points() -> list[dict[str, str]]:
    return [{"module": "workshop_lib.teaching.pull_guard"}]


def _load_jupyter_server_extension(app: Any) -> None:
    """nbgitpuller's routes (as its own loader registers them), each handler guarded."""
    from jupyter_server.utils import url_path_join
    from nbgitpuller._compat import get_base_handler
    from tornado.web import StaticFileHandler

    get_base_handler(app)
    import nbgitpuller
    from nbgitpuller.handlers import (
        LegacyGitSyncRedirectHandler,
        LegacyInteractRedirectHandler,
        SyncHandler,
        UIHandler,
    )

    web_app = app.web_app
    base_url = url_path_join(web_app.settings["base_url"], "git-pull")
    static = os.path.join(os.path.dirname(nbgitpuller.__file__), "static")
    web_app.settings["nbapp"] = app
    web_app.add_handlers(".*", [
        (url_path_join(base_url, "api"), _guarded(SyncHandler)),
        (base_url, _guarded(UIHandler)),
        (url_path_join(web_app.settings["base_url"], "git-sync"), LegacyGitSyncRedirectHandler),
        (url_path_join(web_app.settings["base_url"], "interact"),
         LegacyInteractRedirectHandler),
        (url_path_join(base_url, "static", "(.*)"), StaticFileHandler, {"path": static}),
    ])
