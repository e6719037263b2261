# The service config, mounted at /etc/beamfix/beamfix.toml. Every key is
# described in config/beamfix.toml; this one lists the site's sensors and keeps
# the defaults for the rest. The listen addresses are set in deployment.yaml.
# (A test, tests/deploy.rs, checks that this config is valid.)
apiVersion: v1
kind: ConfigMap
metadata:
  name: beamfix-config
  labels:
    app.kubernetes.io/name: beamfix
data:
  beamfix.toml: |
    [network]
    name = "Rhine near Germersheim"

    [radar]
    timing_sigma_s = 100e-6
    rotation = "clockwise"
    period_min_s = 1.0
    period_max_s = 4.0

    [solver]
    method = "wls"
    max_drms_m = 1000.0

    [tracking]
    stale_after_s = 10.0
    expire_after_s = 120.0

    [dashboard]
    # overlay_geojson_path = "/etc/beamfix/fairway.geojson"

    # Every hit must be signed with its sensor's key (docs/protocol.md). Keys are
    # secrets and stay out of this ConfigMap: deployment.yaml takes them from
    # the Secret beamfix-sensor-keys as BEAMFIX_AUTH__KEYS__<SENSOR ID>
    # variables. Without it the daemon rejects every hit (and names the
    # sensors without a key at start).

    [[sensors]]
    id = "R1"
    lat = 49.21350
    lon = 8.38210

    [[sensors]]
    id = "R2"
    lat = 49.22000
    lon = 8.38180

    [[sensors]]
    id = "R3"
    lat = 49.22650
    lon = 8.38220

    [[sensors]]
    id = "R4"
    lat = 49.21400
    lon = 8.38900

    [[sensors]]
    id = "R5"
    lat = 49.22030
    lon = 8.38920

    [[sensors]]
    id = "R6"
    lat = 49.22620
    lon = 8.38880
