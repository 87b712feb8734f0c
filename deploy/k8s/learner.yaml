# The learner: replay, updates, weight broadcast, checkpoints. Exactly one replica
# (it owns the run directory on the volume), replaced with Recreate so two never write
# the same checkpoints; a long grace period lets it checkpoint on SIGTERM.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: roam-runs
  namespace: roam
  labels:
    app.kubernetes.io/part-of: roam
spec:
  accessModes: ["ReadWriteOnce"]
  resources:
    requests:
      storage: 5Gi
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: roam-learner
  namespace: roam
  labels: &labels
    app.kubernetes.io/name: roam-learner
    app.kubernetes.io/component: learner
    app.kubernetes.io/part-of: roam
spec:
  replicas: 1
  strategy:
    type: Recreate
  selector:
    matchLabels:
      app.kubernetes.io/name: roam-learner
  template:
    metadata:
      labels: *labels
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9464"
        prometheus.io/path: /metrics
    spec:
      terminationGracePeriodSeconds: 60
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      containers:
        - name: learner
          image: roam:dev
          args:
            - learner
            - --config=/etc/roam/config.toml
            # Bind every interface; clients use the Service name of config.toml.
            - --set=transport.learner_addr=0.0.0.0:50051
            - --metrics-addr=0.0.0.0:9464
            - --run-dir=/var/lib/roam/runs/k8s
            # Resume from the volume's checkpoint after a pod restart; start the run
            # when there is none yet.
            - --auto-resume
          env:
            - name: ROAM_TOKEN_FILE
              value: /var/run/roam/token
          ports:
            - { name: grpc, containerPort: 50051 }
            - { name: metrics, containerPort: 9464 }
          readinessProbe:
            grpc: { port: 50051 }
            periodSeconds: 5
          livenessProbe:
            grpc: { port: 50051 }
            initialDelaySeconds: 10
            periodSeconds: 10
            failureThreshold: 6
          resources:
            requests: { cpu: "1", memory: 1Gi }
            limits: { memory: 4Gi }
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
          volumeMounts:
            - { name: config, mountPath: /etc/roam, readOnly: true }
            - { name: token, mountPath: /var/run/roam, readOnly: true }
            - { name: runs, mountPath: /var/lib/roam/runs }
      volumes:
        - name: config
          configMap: { name: roam-config }
        - name: token
          secret: { secretName: roam-token }
        - name: runs
          persistentVolumeClaim: { claimName: roam-runs }
---
apiVersion: v1
kind: Service
metadata:
  name: roam-learner
  namespace: roam
  labels:
    app.kubernetes.io/name: roam-learner
    app.kubernetes.io/part-of: roam
spec:
  selector:
    app.kubernetes.io/name: roam-learner
  ports:
    - { name: grpc, port: 50051, targetPort: grpc, appProtocol: grpc }
    - { name: metrics, port: 9464, targetPort: metrics }
