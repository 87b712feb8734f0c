# Voluntary disruptions (a node drain): the learner is not evicted while it runs (a
# drain waits for its Job to finish, or for `kubectl delete pod`, after which the next
# pod resumes the last checkpoint); actors go one at a time, the run continuing with
# the others. A pod that is not ready may always be evicted.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: roam-learner
  namespace: roam
  labels:
    app.kubernetes.io/part-of: roam
spec:
  maxUnavailable: 0
  unhealthyPodEvictionPolicy: AlwaysAllow
  selector:
    matchLabels:
      app.kubernetes.io/name: roam-learner
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: roam-actor
  namespace: roam
  labels:
    app.kubernetes.io/part-of: roam
spec:
  maxUnavailable: 1
  unhealthyPodEvictionPolicy: AlwaysAllow
  selector:
    matchLabels:
      app.kubernetes.io/name: roam-actor
