# TLS (mutual) on every gRPC link: the base of ../k8s with the `roam-tls` Secret mounted
# at /etc/roam/tls in every pod (ca.pem, cert.pem, key.pem) and the `[tls]` keys set on
# every role's command line. Kept apart from the base because the `[tls]` section is
# new: a configuration loader that does not know a key refuses it, so the base stays
# loadable by every binary. Apply with `kubectl apply -k deploy/tls` after creating
# the Secret (../README.md, "TLS").
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../k8s
patches:
  - target: { group: batch, version: v1, kind: Job, name: roam-learner }
    patch: |-
      - op: add
        path: /spec/template/spec/volumes/-
        value: { name: tls, secret: { secretName: roam-tls, defaultMode: 0444 } }
      - op: add
        path: /spec/template/spec/containers/0/volumeMounts/-
        value: { name: tls, mountPath: /etc/roam/tls, readOnly: true }
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --set=tls.enabled=true
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --set=tls.cert_file="/etc/roam/tls/cert.pem"
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --set=tls.key_file="/etc/roam/tls/key.pem"
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --set=tls.ca_file="/etc/roam/tls/ca.pem"
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --set=tls.require_client_cert=true
  - target: { group: batch, version: v1, kind: Job, name: roam-inference }
    patch: |-
      - op: add
        path: /spec/template/spec/volumes/-
        value: { name: tls, secret: { secretName: roam-tls, defaultMode: 0444 } }
      - op: add
        path: /spec/template/spec/containers/0/volumeMounts/-
        value: { name: tls, mountPath: /etc/roam/tls, readOnly: true }
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --set=tls.enabled=true
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --set=tls.cert_file="/etc/roam/tls/cert.pem"
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --set=tls.key_file="/etc/roam/tls/key.pem"
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --set=tls.ca_file="/etc/roam/tls/ca.pem"
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --set=tls.require_client_cert=true
  - target: { group: batch, version: v1, kind: Job, name: roam-actor }
    patch: |-
      - op: add
        path: /spec/template/spec/volumes/-
        value: { name: tls, secret: { secretName: roam-tls, defaultMode: 0444 } }
      - op: add
        path: /spec/template/spec/containers/0/volumeMounts/-
        value: { name: tls, mountPath: /etc/roam/tls, readOnly: true }
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --set=tls.enabled=true
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --set=tls.cert_file="/etc/roam/tls/cert.pem"
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --set=tls.key_file="/etc/roam/tls/key.pem"
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --set=tls.ca_file="/etc/roam/tls/ca.pem"
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --set=tls.require_client_cert=true
