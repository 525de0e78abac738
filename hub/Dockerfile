# The single-user image for a class on Kubernetes (hub/kubernetes/config.yaml, Zero to
# JupyterHub). Built from the student release, so it holds no solutions and no hidden checks:
#   python -m workshop_lib release --out release
#   docker build -f hub/Dockerfile -t REGISTRY/wrist-workbook:2026-1 release
# (the build context is the release folder; this file is not in it, hence -f).
# NOT TESTED HERE: these machines have neither Docker nor Kubernetes (README says so).
FROM python:3.11-slim

# git for nbgitpuller; tini reaps the kernels' children.
RUN apt-get update && apt-get install -y --no-install-recommends git tini \
    && rm -rf /var/lib/apt/lists/*

# The student requirements only (the release's requirements.txt without its "-e ."), the
# single-user server, nbgitpuller, and the release installed non-editably.
COPY requirements.txt /tmp/requirements-release.txt
RUN grep -v '^-e' /tmp/requirements-release.txt > /tmp/requirements.txt \
    && pip install --no-cache-dir -r /tmp/requirements.txt "jupyterhub>=5.5,<6" \
       "nbgitpuller>=1.3,<2" \
    && rm /tmp/requirements*.txt
COPY . /opt/release
RUN pip install --no-cache-dir --no-deps /opt/release \
    && mkdir -p /usr/local/share/jupyter/lab/settings \
    && printf '{"@jupyterlab/notebook-extension:tracker": {"kernelShutdown": true}}\n' \
       > /usr/local/share/jupyter/lab/settings/overrides.json

# One unprivileged user; the home (a per-student volume) holds ~/workbook, pulled by
# nbgitpuller; the kernel imports that copy, so check() reads the student's exercises.py.
RUN useradd -m -u 1000 -K UMASK=077 jovyan
USER jovyan
WORKDIR /home/jovyan
ENV PYTHONPATH=/home/jovyan/workbook \
    WORKSHOP_DATA=/srv/data \
    JUPYTER_RUNTIME_DIR=/home/jovyan/.kernels
EXPOSE 8888
ENTRYPOINT ["tini", "--"]
CMD ["jupyterhub-singleuser"]
