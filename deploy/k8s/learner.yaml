# The learner: replay, updates, weight broadcast, checkpoints. A training run is finite,
# so the learner is a Job: it exits 0 at its budget (`run.steps`) and is not run again.
# Exactly one pod at a time owns the run directory on the volume (`parallelism: 1`, and
# `podReplacementPolicy: Failed` starts a replacement only once the old pod is gone);
# `--auto-resume` continues from the volume's checkpoint when a pod is restarted (a
# crash, an eviction), and a pod started on a run that already finished exits 0 at once
# without writing anything. A long grace period lets it checkpoint on SIGTERM.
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
apiVersion: batch/v1
kind: Job
metadata:
  name: roam-learner
  namespace: roam
  labels: &labels
    app.kubernetes.io/name: roam-learner
    app.kubernetes.io/component: learner
    app.kubernetes.io/part-of: roam
spec:
  completions: 1
  parallelism: 1
  # As `up`: five failures in a row end the run (each restart resumes the checkpoint).
  backoffLimit: 5
  podReplacementPolicy: Failed
  template:
    metadata:
      labels: *labels
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9464"
        prometheus.io/path: /metrics
    spec:
      restartPolicy: OnFailure
      terminationGracePeriodSeconds: 60
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile: { type: RuntimeDefault }
      containers:
        - name: learner
          image: roam
          args:
            - learner
            - --config=/etc/roam/config/config.toml
            # Bind every interface; clients use the Service name of config.toml.
            - --set=transport.learner_addr=0.0.0.0:50051
            - --metrics-addr=0.0.0.0:9464
            - --run-dir=/var/lib/roam/runs/k8s
            # Resume from the volume's checkpoint after a pod restart; start the run
            # when there is none yet; exit 0 at once when it already finished.
            - --auto-resume
          env:
            - name: ROAM_TOKEN_FILE
              value: /etc/roam/token/token
          ports:
            - { name: grpc, containerPort: 50051 }
            - { name: metrics, containerPort: 9464 }
          # Probes use /healthz on the metrics port (no token, plain HTTP also when the
          # gRPC links use TLS, which kubelet's grpc probe cannot speak). Restoring a
          # large replay takes minutes: the startup probe allows 15 of them before the
          # liveness probe starts counting.
          startupProbe:
            httpGet: { path: /healthz, port: metrics }
            periodSeconds: 10
            failureThreshold: 90
          readinessProbe:
            httpGet: { path: /healthz, port: metrics }
            periodSeconds: 5
          livenessProbe:
            httpGet: { path: /healthz, port: metrics }
            periodSeconds: 10
            failureThreshold: 6
          resources:
            requests: { cpu: "1", memory: 1Gi, ephemeral-storage: 64Mi }
            limits: { memory: 4Gi }
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            runAsNonRoot: true
            capabilities: { drop: ["ALL"] }
            seccompProfile: { type: RuntimeDefault }
          volumeMounts:
            - { name: config, mountPath: /etc/roam/config, readOnly: true }
            - { name: token, mountPath: /etc/roam/token, readOnly: true }
            - { name: tls, mountPath: /etc/roam/tls, readOnly: true }
            - { name: runs, mountPath: /var/lib/roam/runs }
      volumes:
        - name: config
          configMap: { name: roam-config }
        - name: token
          # Owner and group read only: roam refuses a token file others can read.
          secret: { secretName: roam-token, defaultMode: 0440 }
        - name: tls
          secret: { secretName: roam-tls, defaultMode: 0440 }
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
