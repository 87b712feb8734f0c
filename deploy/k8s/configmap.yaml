# The run configuration every pod reads (`--config /etc/roam/config.toml`). Keys and
# sections are those of the embedded default (`orchestrator` DESIGN.md "Configuration");
# anything left out keeps its default. Flags on each container override single keys.
apiVersion: v1
kind: ConfigMap
metadata:
  name: roam-config
  namespace: roam
  labels:
    app.kubernetes.io/part-of: roam
data:
  config.toml: |
    # Only what differs from the embedded default; the roles' addresses come
    # from their flags (Service names), so the transport between pods is gRPC.
    [run]
    name = "k8s"

    [algo]
    kind = "td3"
