# The actors: K simulators each, no network of their own. Scale with
#   kubectl -n roam scale deployment/roam-actor --replicas=N
# Each pod derives its actor id and exploration scale from its pod name (POD_NAME).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: roam-actor
  namespace: roam
  labels: &labels
    app.kubernetes.io/name: roam-actor
    app.kubernetes.io/component: actor
    app.kubernetes.io/part-of: roam
spec:
  replicas: 4
  selector:
    matchLabels:
      app.kubernetes.io/name: roam-actor
  template:
    metadata:
      labels: *labels
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9464"
        prometheus.io/path: /metrics
    spec:
      terminationGracePeriodSeconds: 10
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
      containers:
        - name: actor
          image: roam:dev
          args:
            - actor
            - --config=/etc/roam/config.toml
            - --inference=roam-inference:50052
            - --learner=roam-learner:50051
            - --metrics-addr=0.0.0.0:9464
          env:
            - name: ROAM_TOKEN_FILE
              value: /var/run/roam/token
            - name: POD_NAME
              valueFrom:
                fieldRef: { fieldPath: metadata.name }
          ports:
            - { name: metrics, containerPort: 9464 }
          # Actors serve no gRPC: their health is the metrics server's /healthz,
          # which needs no token.
          readinessProbe:
            httpGet: { path: /healthz, port: metrics }
            periodSeconds: 5
          livenessProbe:
            httpGet: { path: /healthz, port: metrics }
            initialDelaySeconds: 10
            periodSeconds: 10
          resources:
            requests: { cpu: 500m, memory: 128Mi }
            limits: { memory: 512Mi }
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
          volumeMounts:
            - { name: config, mountPath: /etc/roam, readOnly: true }
            - { name: token, mountPath: /var/run/roam, readOnly: true }
      volumes:
        - name: config
          configMap: { name: roam-config }
        - name: token
          secret: { secretName: roam-token }
