# One beamfix instance. Its state (hit windows, tracks) is in memory and every
# sensor must reach the same instance, so it runs as a single replica and is
# replaced, not rolled (two pods at once would each see half the hits).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: beamfix
  labels:
    app.kubernetes.io/name: beamfix
spec:
  replicas: 1
  strategy:
    type: Recreate
  selector:
    matchLabels:
      app.kubernetes.io/name: beamfix
  template:
    metadata:
      labels:
        app.kubernetes.io/name: beamfix
      annotations:
        # For a Prometheus that discovers pods by annotation (deploy/prometheus/
        # prometheus.yml has the matching kubernetes_sd job).
        prometheus.io/scrape: "true"
        prometheus.io/port: "9100"
        prometheus.io/path: /metrics
    spec:
      # Shutdown drains the engine for server.shutdown_grace_ms (5 s) first.
      terminationGracePeriodSeconds: 15
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: beamfix
          image: ghcr.io/beamfix/beamfix:0.1.0
          imagePullPolicy: IfNotPresent
          args: ["--log-json", "serve", "--config", "/etc/beamfix/beamfix.toml"]
          env:
            - name: BEAMFIX_SERVER__UDP_ADDR
              value: "0.0.0.0:4700"
            - name: BEAMFIX_SERVER__TCP_ADDR
              value: "0.0.0.0:4701"
            - name: BEAMFIX_SERVER__HTTP_ADDR
              value: "0.0.0.0:8080"
            - name: BEAMFIX_SERVER__METRICS_ADDR
              value: "0.0.0.0:9100"
            - name: BEAMFIX_LOG
              value: info
          # Sensor keys, one variable per sensor (BEAMFIX_AUTH__KEYS__R1=<hex>),
          # from a Secret kept out of this repository:
          #   kubectl create secret generic beamfix-sensor-keys \
          #     --from-literal=BEAMFIX_AUTH__KEYS__R1=$(openssl rand -hex 32) ...
          # Without it the daemon starts but rejects every hit (`no_key`) and
          # names the sensors without a key in its log.
          envFrom:
            - secretRef:
                name: beamfix-sensor-keys
                optional: true
          ports:
            - name: hits-udp
              containerPort: 4700
              protocol: UDP
            - name: hits-tcp
              containerPort: 4701
              protocol: TCP
            - name: http
              containerPort: 8080
              protocol: TCP
            - name: metrics
              containerPort: 9100
              protocol: TCP
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 10
            timeoutSeconds: 2
            failureThreshold: 3
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 5
            timeoutSeconds: 2
            failureThreshold: 2
          resources:
            requests:
              cpu: 250m
              memory: 128Mi
            limits:
              memory: 512Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: config
              mountPath: /etc/beamfix
              readOnly: true
      volumes:
        - name: config
          configMap:
            name: beamfix-config
