# Zero to JupyterHub (the jupyterhub Helm chart, 4.x) for a class beyond one machine:
#   helm upgrade --install workbook jupyterhub/jupyterhub --namespace workbook \
#     --create-namespace --values hub/kubernetes/config.yaml
# NOT TESTED HERE: these machines have no Kubernetes and no Docker (README says so); the
# settings mirror hub/jupyterhub_config.py, which is tested on one machine.
hub:
  config:
    # Each student logs in as themselves through the university's single sign-on (OIDC), and
    # only the course's group gets in (never allow_all: any account of the university would
    # get a server and a volume). A course run in Canvas or Moodle: LTI13Authenticator
    # (authenticator_class: lti13) with its issuer, client_id and endpoints instead. Both
    # ship in the Zero to JupyterHub hub image.
    JupyterHub:
      authenticator_class: generic-oauth
    GenericOAuthenticator:
      client_id: CHANGE-ME                 # registered with the university's identity provider
      client_secret: CHANGE-ME
      oauth_callback_url: https://hub.example.edu/hub/oauth_callback
      authorize_url: https://sso.example.edu/oidc/authorize
      token_url: https://sso.example.edu/oidc/token
      userdata_url: https://sso.example.edu/oidc/userinfo
      scope: [openid, profile, groups]
      username_claim: preferred_username
      manage_groups: true                  # required for allowed_groups (OAuthenticator 17)
      auth_state_groups_key: oauth_user.groups
      allowed_groups: [wrist-workbook-students]   # the course's group at the provider
      admin_groups: [wrist-workbook-instructors]
  extraConfig:
    workbook: |
      # Kernels on unix sockets (TCP port races at 45 students on one machine), culling.
      c.KubeSpawner.args = [
          "--KernelManager.transport=ipc",
          "--MappingKernelManager.cull_idle_timeout=1200",
          "--MappingKernelManager.cull_interval=60",
          "--MappingKernelManager.cull_connected=True",
      ]

singleuser:
  image:
    name: REGISTRY/wrist-workbook          # built from hub/Dockerfile
    tag: "2026-1"
  # The nbgitpuller link to the release's repository (a git host the cluster can reach),
  # landing on notebook 00.
  defaultUrl: "/git-pull?repo=https%3A%2F%2Fgit.example.org%2Fcourse%2Fworkbook&branch=main&targetpath=workbook&urlpath=lab%2Ftree%2Fworkbook%2Fnotebooks%2F00_introduction.ipynb"
  memory:
    guarantee: 400M                        # one server and one kernel: 0.32 GB measured
    limit: 2G                              # all notebooks open with culling: under 0.8 GB
  cpu:
    guarantee: 0.1
    limit: 1
  storage:
    type: dynamic
    capacity: 1Gi
    homeMountPath: /home/jovyan
    extraVolumes:
      - name: workshop-data
        persistentVolumeClaim:
          claimName: workshop-data         # a ReadOnlyMany claim holding the nine files
          readOnly: true
    extraVolumeMounts:
      - name: workshop-data
        mountPath: /srv/data
        readOnly: true
  extraEnv:
    WORKSHOP_DATA: /srv/data

# Servers idle for an hour are stopped (the hub's idle culler service).
cull:
  enabled: true
  timeout: 3600
  every: 300
