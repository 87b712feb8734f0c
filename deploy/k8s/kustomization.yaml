# kubectl apply -k deploy/k8s   (after creating the roam-token Secret, see README)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - namespace.yaml
  - configmap.yaml
  - learner.yaml
  - inference.yaml
  - actors.yaml
