# Pod Security "restricted" is enforced on the namespace: every roam pod runs as a
# non-root user with RuntimeDefault seccomp, no capabilities and no privilege escalation.
apiVersion: v1
kind: Namespace
metadata:
  name: roam
  labels:
    app.kubernetes.io/part-of: roam
    pod-security.kubernetes.io/enforce: restricted
    pod-security.kubernetes.io/warn: restricted
