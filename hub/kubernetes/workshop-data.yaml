# The class's data on Kubernetes: one read-only volume that every student's pod mounts at
# /srv/data (hub/kubernetes/config.yaml, singleuser.storage.extraVolumes, claim
# "workshop-data"). Apply it before the chart, in the chart's namespace:
#   kubectl apply --namespace workbook -f hub/kubernetes/workshop-data.yaml
# The volume is an NFS export (or any storage offering ReadOnlyMany) that already holds the
# nine files of Input_data/ and the class cache, built once with the image's own python so
# that its keys are the kernels' (README, "The class cache"):
#   docker run --rm --user 0 -v /export/workbook-data:/srv/data REGISTRY/wrist-workbook:2026-1 \
#     python -m workshop_lib class-cache --data /srv/data
# CHECKED, NOT APPLIED: tests/test_kubernetes.py checks these manifests' shape; no cluster
# runs here.
apiVersion: v1
kind: PersistentVolume
metadata:
  name: workshop-data
  labels:
    app.kubernetes.io/part-of: wrist-workbook
spec:
  capacity:
    storage: 1Gi
  accessModes:
    - ReadOnlyMany
  persistentVolumeReclaimPolicy: Retain
  storageClassName: ""                 # bound by name below, never provisioned
  mountOptions:
    - ro
  nfs:
    server: nfs.example.org            # CHANGE-ME: the file server
    path: /export/workbook-data        # CHANGE-ME: the export holding the nine files
    readOnly: true
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: workshop-data
  labels:
    app.kubernetes.io/part-of: wrist-workbook
spec:
  accessModes:
    - ReadOnlyMany
  storageClassName: ""
  volumeName: workshop-data
  resources:
    requests:
      storage: 1Gi
