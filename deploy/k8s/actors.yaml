# The actors: K simulators each, no server of their own. An Indexed Job: each pod's
# completion index is its actor id (`--id`, from the job-completion-index annotation),
# which the learner and the inference server check against `[up] actors` of
# config.toml. An actor exits 0 when the learner finished the run (its Push stream
# ends with the learner's summary), so its index completes; when the learner vanishes
# or is stopped before its budget it exits non-zero (`--learner-may-restart`) and is
# restarted in place to reconnect. To scale, change `completions` and `parallelism`
# here and `actors` there together.
apiVersion: batch/v1
kind: Job
metadata:
  name: roam-actor
  namespace: roam
  labels: &labels
    app.kubernetes.io/name: roam-actor
    app.kubernetes.io/component: actor
    app.kubernetes.io/part-of: roam
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  # Every learner restart costs each actor one reconnect: generous.
  backoffLimit: 100
  template:
    metadata:
      labels: *labels
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9464"
        prometheus.io/path: /metrics
    spec:
      restartPolicy: OnFailure
      terminationGracePeriodSeconds: 10
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile: { type: RuntimeDefault }
      containers:
        - name: actor
          image: roam
          args:
            - actor
            - --config=/etc/roam/config/config.toml
            - --id=$(ROAM_ACTOR_ID)
            # The learner pod is restarted with --auto-resume: when it vanishes, fail (and
            # be restarted to reconnect) rather than stop as if the run were over.
            - --learner-may-restart
            - --metrics-addr=0.0.0.0:9464
          env:
            - name: ROAM_TOKEN_FILE
              value: /etc/roam/token/token
            - name: ROAM_ACTOR_ID
              valueFrom:
                fieldRef: { fieldPath: "metadata.annotations['batch.kubernetes.io/job-completion-index']" }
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
            requests: { cpu: 500m, memory: 128Mi, ephemeral-storage: 64Mi }
            limits: { memory: 512Mi }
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
      volumes:
        - name: config
          configMap: { name: roam-config }
        - name: token
          # Owner and group read only: roam refuses a token file others can read.
          secret: { secretName: roam-token, defaultMode: 0440 }
        - name: tls
          secret: { secretName: roam-tls, defaultMode: 0440 }
---
# Headless: the actor pods' metrics port for scraping.
apiVersion: v1
kind: Service
metadata:
  name: roam-actor
  namespace: roam
  labels:
    app.kubernetes.io/name: roam-actor
    app.kubernetes.io/part-of: roam
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: roam-actor
  ports:
    - { name: metrics, port: 9464, targetPort: metrics }
