"""A student's session on the hub ends at logout, wherever a copy of it went (issue 34).

JupyterHub's own logout clears the browser's cookies and the tokens of that browser's
session, but the login cookie's value is the user's ``cookie_id``, which stays the same: a
copy taken before the logout (by a page on the hub's origin, or from a shared machine) still
logs in afterwards and can mint tokens. And a ``jupyterhub-session-id`` cookie planted before
a login was kept by it, so the attacker knew the session the tokens would be tied to.

What this trusts: nothing a browser sends at login or logout. At every login the session id
is new; at every logout the user's ``cookie_id`` is replaced (every copy of the login cookie,
in any browser, is void) and every API and OAuth token of the user is deleted (tokens minted
with a copied cookie, the server's login tokens). The hub stops the student's server at
logout too (``shutdown_on_logout``), so its server token goes with it.

Used by ``hub/jupyterhub_config.py`` as the class's authenticator (PAM, with these two
handlers); ``hub/install.sh`` copies this file beside it.
"""

from __future__ import annotations

from jupyterhub.auth import PAMAuthenticator
from jupyterhub.handlers.login import LoginHandler, LogoutHandler
from jupyterhub.utils import new_token


class FreshSessionLoginHandler(LoginHandler):
    """The login form, with a new session id at every login (a planted one is replaced)."""

    def set_login_cookie(self, user):
        self.set_session_cookie()
        super().set_login_cookie(user)


class SessionEndingLogoutHandler(LogoutHandler):
    """Logout that voids every copy of the user's login cookie and every token they hold."""

    async def handle_logout(self):
        user = self.current_user
        if user is None:
            return
        orm_user = user.orm_user
        orm_user.cookie_id = new_token()
        for token in list(orm_user.api_tokens):
            self.db.delete(token)
        self.db.commit()
        self.log.info("Ended every session of %s: login cookie and tokens revoked", user.name)


class ClassPAMAuthenticator(PAMAuthenticator):
    """PAM (each student's own system password), with sessions that end at logout."""

    def get_handlers(self, app):
        return [("/login", FreshSessionLoginHandler), ("/logout", SessionEndingLogoutHandler)]
