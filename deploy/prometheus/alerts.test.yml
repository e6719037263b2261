# Unit tests of alerts.yml: promtool test rules deploy/prometheus/alerts.test.yml
rule_files:
  - alerts.yml

evaluation_interval: 1m

tests:
  - name: hits without fixes raise BeamfixNoFixes; hits with fixes do not
    interval: 1m
    input_series:
      - series: 'beamfix_hits_processed_total{instance="a",job="beamfix",transport="udp"}'
        values: '0+600x30'
      - series: 'beamfix_fixes_total{instance="a",job="beamfix",method="wls"}'
        values: '0x30'
      - series: 'beamfix_hits_processed_total{instance="b",job="beamfix",transport="udp"}'
        values: '0+600x30'
      - series: 'beamfix_fixes_total{instance="b",job="beamfix",method="wls"}'
        values: '0+60x30'
    alert_rule_test:
      - eval_time: 3m
        alertname: BeamfixNoFixes
        exp_alerts: []
      - eval_time: 15m
        alertname: BeamfixNoFixes
        exp_alerts:
          - exp_labels:
              severity: critical
              instance: a
            exp_annotations:
              summary: "hits arrive but no fixes are published; beamfix_nofix_total gives the reasons"

  - name: one sensor fewer than earlier raises BeamfixSensorOffline, none raises BeamfixNoSensorsOnline
    interval: 1m
    input_series:
      - series: 'beamfix_sensors_online{instance="a",job="beamfix"}'
        values: '6x10 5x10 0x10'
    alert_rule_test:
      - eval_time: 9m
        alertname: BeamfixSensorOffline
        exp_alerts: []
      - eval_time: 15m
        alertname: BeamfixSensorOffline
        exp_alerts:
          - exp_labels:
              severity: warning
              instance: a
              job: beamfix
            exp_annotations:
              summary: "5 sensors online, fewer than earlier; see /api/v1/sensors"
      - eval_time: 15m
        alertname: BeamfixNoSensorsOnline
        exp_alerts: []
      - eval_time: 26m
        alertname: BeamfixNoSensorsOnline
        exp_alerts:
          - exp_labels:
              severity: critical
              instance: a
              job: beamfix
            exp_annotations:
              summary: "no sensor has sent a hit within server.sensor_offline_after_s"

  - name: fixes between 12.8 and 25.6 m DRMS raise BeamfixFixErrorAboveOmega
    interval: 1m
    input_series:
      - series: 'beamfix_fix_drms_meters_bucket{instance="a",job="beamfix",le="6.4"}'
        values: '0x40'
      - series: 'beamfix_fix_drms_meters_bucket{instance="a",job="beamfix",le="12.8"}'
        values: '0x40'
      - series: 'beamfix_fix_drms_meters_bucket{instance="a",job="beamfix",le="25.6"}'
        values: '0+10x40'
      - series: 'beamfix_fix_drms_meters_bucket{instance="a",job="beamfix",le="+Inf"}'
        values: '0+10x40'
      - series: 'beamfix_fix_drms_meters_bucket{instance="b",job="beamfix",le="6.4"}'
        values: '0+10x40'
      - series: 'beamfix_fix_drms_meters_bucket{instance="b",job="beamfix",le="12.8"}'
        values: '0+10x40'
      - series: 'beamfix_fix_drms_meters_bucket{instance="b",job="beamfix",le="25.6"}'
        values: '0+10x40'
      - series: 'beamfix_fix_drms_meters_bucket{instance="b",job="beamfix",le="+Inf"}'
        values: '0+10x40'
    alert_rule_test:
      - eval_time: 30m
        alertname: BeamfixFixErrorAboveOmega
        exp_alerts:
          - exp_labels:
              severity: warning
              instance: a
            exp_annotations:
              summary: "95th percentile of fix DRMS is 24.96 m, above Omega = 10 m"

  - name: queue-full drops raise BeamfixHitsDropped
    interval: 1m
    input_series:
      - series: 'beamfix_hits_rejected_total{instance="a",job="beamfix",reason="queue_full",transport="udp"}'
        values: '0x5 0+120x10'
      - series: 'beamfix_hits_received_total{instance="a",job="beamfix",transport="udp"}'
        values: '0+100000x15'
    alert_rule_test:
      - eval_time: 4m
        alertname: BeamfixHitsDropped
        exp_alerts: []
      - eval_time: 12m
        alertname: BeamfixHitsDropped
        exp_alerts:
          - exp_labels:
              severity: warning
              instance: a
            exp_annotations:
              summary: "hits dropped on a full queue (2/s); raise server.hit_queue_capacity or engine_shards"

  - name: sustained shedding raises BeamfixShedding, a short spell does not
    interval: 1m
    input_series:
      - series: 'beamfix_hits_pending_total{instance="a",job="beamfix",reason="shed_under_load"}'
        values: '0x5 0+600x20'
      - series: 'beamfix_hits_pending_total{instance="b",job="beamfix",reason="shed_under_load"}'
        values: '0x5 0+600x3 1800x17'
    alert_rule_test:
      - eval_time: 10m
        alertname: BeamfixShedding
        exp_alerts: []
      - eval_time: 20m
        alertname: BeamfixShedding
        exp_alerts:
          - exp_labels:
              severity: warning
              instance: a
            exp_annotations:
              summary: "engines behind, 10 windows/s left unsolved; give the daemon more cores"

  - name: an unanswering daemon raises BeamfixDown
    interval: 1m
    input_series:
      - series: 'up{instance="beamfix:9100",job="beamfix"}'
        values: '1x3 0x5'
    alert_rule_test:
      - eval_time: 3m
        alertname: BeamfixDown
        exp_alerts: []
      - eval_time: 7m
        alertname: BeamfixDown
        exp_alerts:
          - exp_labels:
              severity: critical
              instance: "beamfix:9100"
              job: beamfix
            exp_annotations:
              summary: "beamfix metrics endpoint beamfix:9100 is not answering"
