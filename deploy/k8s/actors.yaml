# The actors: K simulators each, no server of their own. A StatefulSet, so that each
# pod has a stable ordinal: it is the pod's actor id (`--id`, from the pod-index label,
# Kubernetes >= 1.28), which the learner and the inference server check against
# `[up] actors` of config.toml. To scale, change `replicas` here and `actors` there
# together and `kubectl apply -k deploy/k8s` (the new config rolls the other pods).
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: roam-actor
  namespace: roam
  labels: &labels
    app.kubernetes.io/name: roam-actor
    app.kubernetes.io/component: actor
    app.kubernetes.io/part-of: roam
spec:
  serviceName: roam-actor
  podManagementPolicy: Parallel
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
            - --id=$(ROAM_ACTOR_ID)
            # The learner pod restarts with --auto-resume: when it vanishes, fail (and
            # be restarted to reconnect) rather than stop as if the run were over.
            - --learner-may-restart
            - --metrics-addr=0.0.0.0:9464
          env:
            - name: ROAM_TOKEN_FILE
              value: /var/run/roam/token
            - name: ROAM_ACTOR_ID
              valueFrom:
                fieldRef: { fieldPath: "metadata.labels['apps.kubernetes.io/pod-index']" }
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
---
# The StatefulSet's governing Service (headless): stable DNS names per actor pod, and
# their metrics port for scraping.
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
