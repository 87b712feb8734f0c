# kubectl apply -k deploy/k8s   (after creating the roam-token and roam-tls Secrets,
# see ../README.md)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: roam
resources:
  - namespace.yaml
  - learner.yaml
  - inference.yaml
  - actors.yaml
  - networkpolicy.yaml
  - pdb.yaml
# Every container names the image `roam`; this entry says which one runs.
images:
  - name: roam
    newName: roam
    newTag: dev
configMapGenerator:
  - name: roam-config
    files:
      - config.toml
    options:
      labels:
        app.kubernetes.io/part-of: roam
