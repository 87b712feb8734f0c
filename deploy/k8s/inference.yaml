# The inference server: batches observations of all actors, runs the current policy,
# pulls new weights from the learner. A Job, like the learner: when the learner
# finishes its run it ends the weights stream cleanly, the server answers its actors
# until they have stopped too (3 s without a request) and exits 0. A learner that
# fails or is restarted ends the stream with UNAVAILABLE instead: the server keeps
# serving and reconnects.
apiVersion: batch/v1
kind: Job
metadata:
  name: roam-inference
  namespace: roam
  labels: &labels
    app.kubernetes.io/name: roam-inference
    app.kubernetes.io/component: inference
    app.kubernetes.io/part-of: roam
spec:
  completions: 1
  parallelism: 1
  backoffLimit: 20
  template:
    metadata:
      labels: *labels
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9464"
        prometheus.io/path: /metrics
    spec:
      restartPolicy: OnFailure
      terminationGracePeriodSeconds: 15
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile: { type: RuntimeDefault }
      containers:
        - name: inference
          image: roam
          args:
            - inference
            - --config=/etc/roam/config/config.toml
            # Bind every interface; actors use the Service name of config.toml.
            - --set=transport.inference_addr=0.0.0.0:50052
            - --metrics-addr=0.0.0.0:9464
          env:
            - name: ROAM_TOKEN_FILE
              value: /etc/roam/token/token
          ports:
            - { name: grpc, containerPort: 50052 }
            - { name: metrics, containerPort: 9464 }
          readinessProbe:
            httpGet: { path: /healthz, port: metrics }
            periodSeconds: 5
          livenessProbe:
            httpGet: { path: /healthz, port: metrics }
            initialDelaySeconds: 10
            periodSeconds: 10
          resources:
            requests: { cpu: "1", memory: 256Mi, ephemeral-storage: 64Mi }
            limits: { memory: 1Gi }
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
