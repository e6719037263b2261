# Loads deploy/grafana/dashboards/*.json (mounted at /var/lib/grafana/dashboards).
apiVersion: 1
providers:
  - name: beamfix
    folder: beamfix
    type: file
    allowUiUpdates: false
    options:
      path: /var/lib/grafana/dashboards
