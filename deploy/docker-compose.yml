# beamfix with Prometheus (scraping it, evaluating deploy/prometheus/alerts.yml)
# and Grafana (the dashboard of deploy/grafana/dashboards/beamfix.json).
#
#   docker compose -f deploy/docker-compose.yml up --build
#
# Then: the operator page at http://127.0.0.1:8080/, Prometheus at
# http://127.0.0.1:9090/alerts, Grafana at http://127.0.0.1:3000/ (admin/admin
# on first login). Sensors send hits to UDP 4700 / TCP 4701 of this host; to try
# it without sensors, feed it from the simulator, which signs with the keys of
# the config you mount ([auth.keys]; a hit from a sensor without a key is
# rejected, docs/protocol.md):
#   cargo run --release -- simulate --scenario config/scenarios/rhine.toml \
#       --send udp://127.0.0.1:4700 --speed 1 --keys-from my-beamfix.toml
# Every port is published on loopback only; API tokens are set in [api].
name: beamfix

services:
  beamfix:
    build:
      context: ..
      dockerfile: Dockerfile
    image: beamfix:local
    restart: unless-stopped
    volumes:
      # Replace with your site's config (every key: config/beamfix.toml).
      - ../config/beamfix.toml:/etc/beamfix/beamfix.toml:ro
    ports:
      - "127.0.0.1:4700:4700/udp"
      - "127.0.0.1:4701:4701/tcp"
      - "127.0.0.1:8080:8080/tcp"
      - "127.0.0.1:9100:9100/tcp"

  prometheus:
    image: prom/prometheus:v2.53.0
    restart: unless-stopped
    command:
      - --config.file=/etc/prometheus/prometheus.yml
      - --storage.tsdb.retention.time=15d
    volumes:
      - ./prometheus/prometheus.yml:/etc/prometheus/prometheus.yml:ro
      - ./prometheus/alerts.yml:/etc/prometheus/alerts.yml:ro
      - prometheus-data:/prometheus
    ports:
      - "127.0.0.1:9090:9090/tcp"
    depends_on:
      - beamfix

  grafana:
    image: grafana/grafana:11.1.0
    restart: unless-stopped
    environment:
      GF_AUTH_ANONYMOUS_ENABLED: "false"
      GF_DASHBOARDS_DEFAULT_HOME_DASHBOARD_PATH: /var/lib/grafana/dashboards/beamfix.json
    volumes:
      - ./grafana/provisioning:/etc/grafana/provisioning:ro
      - ./grafana/dashboards:/var/lib/grafana/dashboards:ro
      - grafana-data:/var/lib/grafana
    ports:
      - "127.0.0.1:3000:3000/tcp"
    depends_on:
      - prometheus

volumes:
  prometheus-data:
  grafana-data:
