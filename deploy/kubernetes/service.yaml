# The API, dashboard and metrics inside the cluster.
apiVersion: v1
kind: Service
metadata:
  name: beamfix
  labels:
    app.kubernetes.io/name: beamfix
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: beamfix
  ports:
    - name: http
      port: 8080
      targetPort: http
      protocol: TCP
    - name: metrics
      port: 9100
      targetPort: metrics
      protocol: TCP
---
# Hit ingest for the shore sensors, which are outside the cluster: UDP and TCP
# on one load-balancer address (mixed protocols need Kubernetes 1.26 or later).
# Sensors sign their hits (HMAC-SHA256, [auth.keys]); restrict the sources to the
# sensors' network all the same.
apiVersion: v1
kind: Service
metadata:
  name: beamfix-ingest
  labels:
    app.kubernetes.io/name: beamfix
spec:
  type: LoadBalancer
  externalTrafficPolicy: Local
  loadBalancerSourceRanges:
    - 10.0.0.0/8
  selector:
    app.kubernetes.io/name: beamfix
  ports:
    - name: hits-udp
      port: 4700
      targetPort: hits-udp
      protocol: UDP
    - name: hits-tcp
      port: 4701
      targetPort: hits-tcp
      protocol: TCP
