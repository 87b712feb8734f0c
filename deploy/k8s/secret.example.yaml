# The shared bearer token of the gRPC links and /metrics (roam_telemetry::auth).
# Do not commit a real token: create it with
#   kubectl -n roam create secret generic roam-token --from-literal=token="$(openssl rand -hex 32)"
# This example exists so the manifests are complete; it is not part of kustomization.yaml.
apiVersion: v1
kind: Secret
metadata:
  name: roam-token
  namespace: roam
type: Opaque
stringData:
  token: replace-me-with-a-random-token
