# Alerts on beamfix's metrics (every name is declared in src/metrics.rs and
# listed in docs/api.md). Unit tests of these rules: alerts.test.yml, run with
#   promtool test rules deploy/prometheus/alerts.test.yml
#
# Omega, the largest acceptable 95th-percentile fix error, is 10 m here (IMO
# MSC.1/Circ.1575 accuracy level B, harbour and restricted waters); change the
# number in BeamfixFixErrorAboveOmega to your site's requirement.
groups:
  - name: beamfix
    rules:
      - alert: BeamfixDown
        expr: up{job=~"beamfix|kubernetes-pods"} == 0
        for: 1m
        labels:
          severity: critical
        annotations:
          summary: "beamfix metrics endpoint {{ $labels.instance }} is not answering"

      - alert: BeamfixNoSensorsOnline
        expr: beamfix_sensors_online == 0
        for: 2m
        labels:
          severity: critical
        annotations:
          summary: "no sensor has sent a hit within server.sensor_offline_after_s"

      - alert: BeamfixSensorOffline
        # The daemon counts sensors online, not which: an alert means fewer are
        # heard now than at best during the last 6 h. GET /api/v1/sensors (or the
        # dashboard) says which one.
        expr: beamfix_sensors_online < max_over_time(beamfix_sensors_online[6h])
        for: 2m
        labels:
          severity: warning
        annotations:
          summary: "{{ $value }} sensors online, fewer than earlier; see /api/v1/sensors"

      - alert: BeamfixNoFixes
        # Hits keep arriving but no window gives a position.
        expr: |
          sum by (instance) (rate(beamfix_hits_processed_total[5m])) > 0
          and
          sum by (instance) (rate(beamfix_fixes_total[5m])) == 0
        for: 5m
        labels:
          severity: critical
        annotations:
          summary: "hits arrive but no fixes are published; beamfix_nofix_total gives the reasons"

      - alert: BeamfixFixErrorAboveOmega
        expr: |
          histogram_quantile(0.95, sum by (instance, le) (rate(beamfix_fix_drms_meters_bucket[10m]))) > 10
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "95th percentile of fix DRMS is {{ $value | humanize }} m, above Omega = 10 m"

      - alert: BeamfixHitsDropped
        # A full hit queue (UDP only: TCP and HTTP senders wait instead).
        expr: sum by (instance) (rate(beamfix_hits_rejected_total{reason="queue_full"}[5m])) > 0
        for: 1m
        labels:
          severity: warning
        annotations:
          summary: "hits dropped on a full queue ({{ $value | humanize }}/s); raise server.hit_queue_capacity or engine_shards"

      - alert: BeamfixShedding
        # Engines behind for ten minutes solve only some windows
        # (server.shed_from_queue_share; no hit is lost, fixes come less
        # often): the host is short of CPU for this traffic.
        expr: sum by (instance) (rate(beamfix_hits_pending_total{reason="shed_under_load"}[5m])) > 0
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "engines behind, {{ $value | humanize }} windows/s left unsolved; give the daemon more cores"

      - alert: BeamfixHitsRejected
        # More than 5 % of received hit lines rejected (malformed, unknown
        # sensor, too late, ...): usually a misconfigured sensor.
        expr: |
          sum by (instance) (rate(beamfix_hits_rejected_total[10m]))
            / sum by (instance) (rate(beamfix_hits_received_total[10m])) > 0.05
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "{{ $value | humanizePercentage }} of hit lines rejected; beamfix_hits_rejected_total has the reasons"

      - alert: BeamfixStreamMessagesDropped
        # Stream clients losing messages by lag or disconnection (coalescing of a
        # busy client is expected and not alerted on).
        expr: sum by (instance) (rate(beamfix_ws_dropped_messages_total{reason=~"lagged|disconnected"}[5m])) > 0
        for: 5m
        labels:
          severity: warning
        annotations:
          summary: "WebSocket clients are missing messages ({{ $value | humanize }}/s)"

      - alert: BeamfixHitQueueBacklog
        expr: beamfix_queue_depth{queue="hits"} > 10000
        for: 2m
        labels:
          severity: warning
        annotations:
          summary: "{{ $value }} hits waiting for the engine"
