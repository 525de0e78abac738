"""The hub's settings for the live class view (``hub/class_view.py``), in one place.

``hub/jupyterhub_config.py`` calls :func:`configure_class_view` after its own settings. It adds
the service (started and stopped by the hub), the custom read scope and who holds it (the
instructors, ``admin_users``), the access every student's server token needs to post its
checks, and the environment variable that tells a student's kernel where to post
(``WORKSHOP_CLASS_VIEW_URL``; without it ``check()`` records nothing).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from class_view import READ_SCOPE, SERVICE_NAME

#: Port of the service on 127.0.0.1 (the kernels post there directly; browsers go through the
#: hub's proxy at /services/class-view/).
DEFAULT_PORT = 10_181
#: The scope a token needs to reach the service at all (students post, instructors read).
ACCESS_SCOPE = f"access:services!service={SERVICE_NAME}"


def configure_class_view(c, admins, state_dir: Path, roster: Path | None = None,
                         port: int | None = None) -> str:
    """Add the live class view to the config ``c``; returns the service's URL. ``roster``:
    the class list (one user name a line), so the page shows who has not started."""
    port = port or int(os.environ.get("WORKBOOK_CLASS_VIEW_PORT", DEFAULT_PORT))
    url = f"http://127.0.0.1:{port}"
    # append and update, never assignment: the warm-up service and role of hub_settings.py
    # (and any other part of the config) stay.
    c.JupyterHub.services.append({
        "name": SERVICE_NAME,
        "url": url,
        "command": [sys.executable, str(Path(__file__).with_name("class_view.py"))],
        "environment": {"CLASS_VIEW_STATE_DIR": str(state_dir),
                        **({"CLASS_VIEW_ROSTER": str(roster)} if roster else {})},
        "oauth_client_allowed_scopes": [READ_SCOPE],
        "oauth_no_confirm": True,
        "display": True,
    })
    c.JupyterHub.custom_scopes = {READ_SCOPE: {
        "description": "see every student's checks live (the class view)"}}
    # Every user may reach the service (to post their own checks; the page needs more).
    c.JupyterHub.load_roles.append({"name": "user", "scopes": ["self", ACCESS_SCOPE]})
    c.JupyterHub.load_roles.append({"name": "class-view-instructors",
                                    "scopes": [READ_SCOPE, ACCESS_SCOPE],
                                    "users": sorted(admins)})
    # The server's token ($JUPYTERHUB_API_TOKEN, which the kernel inherits) gets the access
    # scope beside the server role's own, so a check can post with it.
    c.Spawner.server_token_scopes = ["users:activity!user", "access:servers!server",
                                     ACCESS_SCOPE]
    records_url = f"{url}/services/{SERVICE_NAME}/api/records"
    c.Spawner.environment.update({"WORKSHOP_CLASS_VIEW_URL": records_url})
    return url
