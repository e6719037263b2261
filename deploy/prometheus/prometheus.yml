# Prometheus for beamfix, as deploy/docker-compose.yml runs it: it scrapes the
# beamfix container and evaluates deploy/prometheus/alerts.yml.
global:
  scrape_interval: 15s
  evaluation_interval: 15s

rule_files:
  - alerts.yml

scrape_configs:
  - job_name: beamfix
    metrics_path: /metrics
    static_configs:
      - targets: ["beamfix:9100"]

# Inside Kubernetes, a Prometheus built with Kubernetes service discovery (the
# upstream one; Debian's promtool, used by CI, lacks it) finds the pod by the
# prometheus.io/* annotations of deploy/kubernetes/deployment.yaml with this job:
#
#   - job_name: kubernetes-pods
#     kubernetes_sd_configs:
#       - role: pod
#     relabel_configs:
#       - source_labels: [__meta_kubernetes_pod_annotation_prometheus_io_scrape]
#         action: keep
#         regex: "true"
#       - source_labels: [__meta_kubernetes_pod_annotation_prometheus_io_path]
#         action: replace
#         target_label: __metrics_path__
#         regex: (.+)
#       - source_labels: [__address__, __meta_kubernetes_pod_annotation_prometheus_io_port]
#         action: replace
#         regex: ([^:]+)(?::\d+)?;(\d+)
#         replacement: $1:$2
#         target_label: __address__
#       - source_labels: [__meta_kubernetes_namespace]
#         target_label: namespace
#       - source_labels: [__meta_kubernetes_pod_name]
#         target_label: pod
#       - source_labels: [__meta_kubernetes_pod_label_app_kubernetes_io_name]
#         target_label: app
