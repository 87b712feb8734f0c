# For clusters running the Prometheus Operator (needs its CRDs): scrape every roam pod's
# `metrics` port, sending the shared token (the Secret of ../secret.example.yaml).
# Without the operator, the pods' prometheus.io/* annotations and ../../prometheus.yml
# do the same.
apiVersion: monitoring.coreos.com/v1
kind: PodMonitor
metadata:
  name: roam
  namespace: roam
  labels:
    app.kubernetes.io/part-of: roam
spec:
  selector:
    matchLabels:
      app.kubernetes.io/part-of: roam
  podMetricsEndpoints:
    - port: metrics
      path: /metrics
      interval: 15s
      authorization:
        type: Bearer
        credentials:
          name: roam-token
          key: token
      relabelings:
        - sourceLabels: [__meta_kubernetes_pod_label_app_kubernetes_io_component]
          targetLabel: role
        - sourceLabels: [__meta_kubernetes_pod_name]
          targetLabel: instance
