"""Write the generated blocks of ``hub/kubernetes/config.yaml`` from ``hub/hub_settings.py``.

    python hub/kubernetes/generate.py          # rewrite them in place
    python hub/kubernetes/generate.py --check  # exit 1 (one line) when the file is stale

A generated block lies between a ``# BEGIN generated (NAME) ...`` line and a ``# END
generated`` line at the same indentation; everything outside the blocks is the file's own
(the authenticator, the image, the volumes: hand-written). ``tests/test_kubernetes.py`` runs
the check, so a setting changed on one machine and not here fails the tests.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
import hub_settings  # noqa: E402 (hub/, the one source)

CONFIG = HERE / "config.yaml"
MARK = "by hub/kubernetes/generate.py from hub/hub_settings.py: do not edit"
BLOCK = re.compile(r"^(?P<indent> *)# BEGIN generated \((?P<name>[\w-]+)\)[^\n]*\n"
                   r"(?P<body>.*?)"
                   r"^(?P=indent)# END generated\n", re.MULTILINE | re.DOTALL)


def server_args_block() -> list[str]:
    """``hub.extraConfig``: the single-user server's arguments on Kubernetes."""
    lines = ["workbook-server-args: |",
             "  # The single-user server's arguments: jupyter_server's culling of idle kernels",
             "  # and servers; kernels on TCP (hub_settings.POD_ARGS: one pod per student has no",
             "  # port race, and unix sockets on a network home volume can fail).",
             "  c.KubeSpawner.args = ["]
    lines += [f'      "{argument}",' for argument in hub_settings.POD_ARGS]
    return lines + ["  ]"]


def cull_block() -> list[str]:
    """The chart's idle-server culler, stopping servers as the one machine's do."""
    return ["# Servers idle for an hour are stopped (the hub's idle culler service).",
            "cull:",
            "  enabled: true",
            f"  timeout: {hub_settings.SERVER_IDLE_TIMEOUT_S}",
            "  every: 300"]


BLOCKS = {"server-args": server_args_block, "cull": cull_block}


def generated(text: str) -> str:
    """``text`` with every generated block made afresh; ValueError when one is missing."""
    found = {match["name"] for match in BLOCK.finditer(text)}
    missing = sorted(set(BLOCKS) - found) + sorted(found - set(BLOCKS))
    if missing:
        raise ValueError(f"{CONFIG}: generated block(s) {', '.join(missing)} missing or "
                         f"unknown (expected {', '.join(BLOCKS)})")

    def render(match):
        indent = match["indent"]
        body = "".join(f"{indent}{line}\n".replace(f"{indent}\n", "\n")
                       for line in BLOCKS[match["name"]]())
        return (f"{indent}# BEGIN generated ({match['name']}) {MARK}\n{body}"
                f"{indent}# END generated\n")

    return BLOCK.sub(render, text)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true",
                        help="only say whether config.yaml is what the generator makes")
    args = parser.parse_args(argv)
    text = CONFIG.read_text(encoding="utf-8")
    try:
        fresh = generated(text)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if args.check:
        if fresh != text:
            print(f"error: {CONFIG} is stale: run python hub/kubernetes/generate.py",
                  file=sys.stderr)
            return 1
        return 0
    if fresh != text:
        CONFIG.write_text(fresh, encoding="utf-8")
        print(f"wrote:   {CONFIG}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
