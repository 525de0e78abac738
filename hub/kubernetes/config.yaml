# Zero to JupyterHub (the jupyterhub Helm chart, pinned: 4.4.0) for a class beyond one machine
# (README, "Beyond one machine: Kubernetes"):
#   kubectl create namespace workbook
#   kubectl apply --namespace workbook -f hub/kubernetes/workshop-data.yaml
#   helm upgrade --install workbook jupyterhub/jupyterhub --version 4.4.0 \
#     --namespace workbook --values hub/kubernetes/config.yaml
# CHECKED, NOT RUN: no cluster runs here. tests/test_kubernetes.py validates this file merged
# over the pinned chart's defaults against its schema (hub/kubernetes/chart-4.4.0/), and
# checks that the blocks marked "generated" are what hub/kubernetes/generate.py makes from
# hub/hub_settings.py, the one-machine hub's own source (edit that, then run the generator).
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
    # BEGIN generated (server-args) by hub/kubernetes/generate.py from hub/hub_settings.py: do not edit
    workbook-server-args: |
      # The single-user server's arguments: jupyter_server's culling of idle kernels
      # and servers; kernels on TCP (hub_settings.POD_ARGS: one pod per student has no
      # port race, and unix sockets on a network home volume can fail).
      c.KubeSpawner.args = [
          "--LabApp.extension_manager=readonly",
          "--ServerApp.jpserver_extensions=jupyter_lsp=False",
          "--ServerApp.jpserver_extensions=notebook_shim=False",
          "--ServerApp.jpserver_extensions=nbgitpuller=False",
          "--ServerApp.jpserver_extensions=workshop_lib.teaching.pull_guard=True",
          "--MappingKernelManager.cull_idle_timeout=1200",
          "--MappingKernelManager.cull_interval=60",
          "--MappingKernelManager.cull_connected=True",
          "--MappingKernelManager.cull_busy=False",
          "--ServerApp.shutdown_no_activity_timeout=3600",
      ]
    # END generated

singleuser:
  image:
    name: REGISTRY/wrist-workbook          # built from hub/Dockerfile
    tag: "2026-1"
  # The nbgitpuller link to the release's repository (a git host the cluster can reach),
  # landing on notebook 00.
  defaultUrl: "/git-pull?repo=https%3A%2F%2Fgit.example.org%2Fcourse%2Fworkbook&branch=main&targetpath=workbook&urlpath=lab%2Ftree%2Fworkbook%2Fnotebooks%2F00_introduction.ipynb"
  # The chart's default policy lets a student's pod reach public addresses only: a git host
  # on the campus network (a private address) would be unreachable for nbgitpuller. This rule
  # lets the pods reach that one host over HTTPS; put its address here (`getent hosts
  # git.example.org`), or its subnet. (`egressAllowRules.privateIPs: true` would open every
  # private address instead: the campus's other machines too.)
  networkPolicy:
    enabled: true
    egress:
      - to:
          - ipBlock:
              cidr: 10.0.0.10/32           # CHANGE-ME: the campus git host's address
        ports:
          - port: 443
            protocol: TCP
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
          claimName: workshop-data         # hub/kubernetes/workshop-data.yaml makes it
          readOnly: true
    extraVolumeMounts:
      - name: workshop-data
        mountPath: /srv/data
        readOnly: true
  extraEnv:
    WORKSHOP_DATA: /srv/data
    # What a pull link may take (workshop_lib/teaching/pull_guard.py): the repository and
    # the folder of defaultUrl above, exactly.
    WORKBOOK_PULL_REPO: https://git.example.org/course/workbook
    WORKBOOK_PULL_TARGET: workbook
    # One BLAS thread per kernel, as on one machine (hub/jupyterhub_config.py says why).
    OPENBLAS_NUM_THREADS: "1"
    OMP_NUM_THREADS: "1"
    MKL_NUM_THREADS: "1"

# BEGIN generated (cull) by hub/kubernetes/generate.py from hub/hub_settings.py: do not edit
# Servers idle for an hour are stopped (the hub's idle culler service).
cull:
  enabled: true
  timeout: 3600
  every: 300
# END generated
