# The inference server: batches observations of all actors, runs the current policy,
# pulls new weights from the learner.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: roam-inference
  namespace: roam
  labels: &labels
    app.kubernetes.io/name: roam-inference
    app.kubernetes.io/component: inference
    app.kubernetes.io/part-of: roam
spec:
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: roam-inference
  template:
    metadata:
      labels: *labels
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9464"
        prometheus.io/path: /metrics
    spec:
      terminationGracePeriodSeconds: 15
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
      containers:
        - name: inference
          image: roam:dev
          args:
            - inference
            - --config=/etc/roam/config.toml
            # Bind every interface; actors use the Service name of config.toml.
            - --set=transport.inference_addr=0.0.0.0:50052
            - --metrics-addr=0.0.0.0:9464
          env:
            - name: ROAM_TOKEN_FILE
              value: /var/run/roam/token
          ports:
            - { name: grpc, containerPort: 50052 }
            - { name: metrics, containerPort: 9464 }
          readinessProbe:
            grpc: { port: 50052 }
            periodSeconds: 5
          livenessProbe:
            grpc: { port: 50052 }
            initialDelaySeconds: 10
            periodSeconds: 10
          resources:
            requests: { cpu: "1", memory: 256Mi }
            limits: { memory: 1Gi }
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
---
apiVersion: v1
kind: Service
metadata:
  name: roam-inference
  namespace: roam
  labels:
    app.kubernetes.io/name: roam-inference
    app.kubernetes.io/part-of: roam
spec:
  selector:
    app.kubernetes.io/name: roam-inference
  ports:
    - { name: grpc, port: 50052, targetPort: grpc, appProtocol: grpc }
    - { name: metrics, port: 9464, targetPort: metrics }
