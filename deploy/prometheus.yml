# Prometheus scrape configuration for roam.
#
# Local runs (`orchestrator up`): scrape the orchestrator's aggregate endpoint, which
# already merges every child (counters summed, gauges labelled role/instance).
# Kubernetes: discover the pods annotated prometheus.io/scrape=true in namespace roam
# and scrape each role directly; role and instance come from pod labels.
global:
  scrape_interval: 15s
  evaluation_interval: 15s

scrape_configs:
  - job_name: roam-local
    metrics_path: /metrics
    # Keep the role/instance labels the aggregate endpoint puts on each child's
    # gauges (roam_scrape_up{role="learner"}, which the alerts use).
    honor_labels: true
    static_configs:
      - targets: ["127.0.0.1:9464"]
        labels:
          role: orchestrator
    # With ROAM_TOKEN set for `up`, /metrics requires it:
    # authorization:
    #   type: Bearer
    #   credentials_file: /etc/prometheus/roam-token

  - job_name: roam-k8s
    kubernetes_sd_configs:
      - role: pod
        namespaces:
          names: [roam]
    authorization:
      type: Bearer
      credentials_file: /etc/prometheus/roam-token
    relabel_configs:
      - source_labels: [__meta_kubernetes_pod_annotation_prometheus_io_scrape]
        action: keep
        regex: "true"
      - source_labels: [__meta_kubernetes_pod_annotation_prometheus_io_path]
        target_label: __metrics_path__
        regex: (.+)
      - source_labels: [__address__, __meta_kubernetes_pod_annotation_prometheus_io_port]
        regex: ([^:]+)(?::\d+)?;(\d+)
        replacement: $1:$2
        target_label: __address__
      - source_labels: [__meta_kubernetes_pod_label_app_kubernetes_io_component]
        target_label: role
      - source_labels: [__meta_kubernetes_pod_name]
        target_label: instance
