apiVersion: v1
kind: Namespace
metadata:
  name: roam
  labels:
    app.kubernetes.io/part-of: roam
