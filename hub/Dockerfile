# syntax=docker/dockerfile:1
# The single-user image for a class on Kubernetes (hub/kubernetes/config.yaml, Zero to
# JupyterHub). Built from the student release, so it holds no solutions and no hidden checks:
#   python -m workshop_lib release --out release
#   docker build -f hub/Dockerfile --build-context hub=hub -t REGISTRY/wrist-workbook:2026-1 release
# (the build context is the release folder; this file is not in it, hence -f; the named
# context "hub" is this folder, for JupyterLab's overrides.json: one file, never re-typed).
# NOT BUILT HERE: these machines have no Docker; tests/test_kubernetes.py checks its text.
FROM python:3.11-slim

# git for nbgitpuller; tini reaps the kernels' children.
RUN apt-get update && apt-get install -y --no-install-recommends git tini \
    && rm -rf /var/lib/apt/lists/*

# The student requirements only (the release's requirements.txt without its "-e ."), the
# hub's (the single-user server, nbgitpuller: hub/requirements-hub.txt, as on one machine),
# and the release installed non-editably.
COPY requirements.txt /tmp/requirements-release.txt
COPY --from=hub requirements-hub.txt requirements-hub-remove.txt /tmp/
RUN grep -v '^-e' /tmp/requirements-release.txt > /tmp/requirements.txt \
    && pip install --no-cache-dir -r /tmp/requirements.txt -r /tmp/requirements-hub.txt \
    && pip uninstall -y -r /tmp/requirements-hub-remove.txt \
    && rm /tmp/requirements*.txt
COPY . /opt/release
RUN pip install --no-cache-dir --no-deps /opt/release
# JupyterLab's settings overrides: the one-machine hub's own file, copied, never re-typed.
COPY --from=hub overrides.json /usr/local/share/jupyter/lab/settings/overrides.json

# One unprivileged user; the home (a per-student volume) holds ~/workbook, pulled by
# nbgitpuller; the kernel imports that copy, so check() reads the student's exercises.py.
RUN useradd -m -u 1000 -K UMASK=077 jovyan
USER jovyan
WORKDIR /home/jovyan
# Kernels on TCP (the chart's KubeSpawner.args, hub/hub_settings.POD_ARGS): their connection
# files in the pod's own /tmp, not on the home volume (NFS, SMB, FUSE: no unix sockets there,
# and jupyter's 0600 check of the files can fail on such a volume).
ENV PYTHONPATH=/home/jovyan/workbook \
    WORKSHOP_DATA=/srv/data \
    JUPYTER_RUNTIME_DIR=/tmp/jupyter-runtime
EXPOSE 8888
ENTRYPOINT ["tini", "--"]
CMD ["jupyterhub-singleuser"]
