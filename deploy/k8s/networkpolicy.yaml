# Only roam's own pods reach the data ports (the learner's 50051, the inference
# server's 50052). The metrics port is open to scrapers (its /metrics and /status
# require the token; /healthz is the kubelet's probe, which NetworkPolicies do not
# block). Egress is not restricted.
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: roam-data-ports
  namespace: roam
  labels:
    app.kubernetes.io/part-of: roam
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/part-of: roam
  policyTypes: ["Ingress"]
  ingress:
    - from:
        - podSelector:
            matchLabels:
              app.kubernetes.io/part-of: roam
      ports:
        - { protocol: TCP, port: 50051 }
        - { protocol: TCP, port: 50052 }
    - ports:
        - { protocol: TCP, port: 9464 }
