# kubectl apply -k deploy/k8s   (after creating the roam-token Secret, see ../README.md)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: roam
resources:
  - namespace.yaml
  - learner.yaml
  - inference.yaml
  - actors.yaml
configMapGenerator:
  - name: roam-config
    files:
      - config.toml
    options:
      labels:
        app.kubernetes.io/part-of: roam
