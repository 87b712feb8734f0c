# Alerts on roam's metrics (names: ../README.md, "Metrics"), as a Prometheus
# Operator PrometheusRule: `kubectl apply -f deploy/monitoring/alerts.yaml`.
# Plain Prometheus: the `groups:` under `spec:` is a rules file as it stands
# (`rule_files:` in prometheus.yml). telemetry/tests/monitoring.rs checks that every
# metric named here exists in roam's registry, that the rules pass
# `promtool check rules`, and that each alert fires (and stays quiet) on the series
# of alerts.test.yaml (`promtool test rules`).
apiVersion: monitoring.coreos.com/v1
kind: PrometheusRule
metadata:
  name: roam
  namespace: roam
  labels:
    app.kubernetes.io/part-of: roam
spec:
  groups:
    - name: roam
      rules:
        # Kubernetes: Prometheus's own `up` of the learner pod (role from the pod's
        # app.kubernetes.io/component label). `orchestrator up`: its aggregate
        # endpoint's roam_scrape_up for the learner child. Either way, no learner
        # series at all is down too.
        - alert: RoamLearnerDown
          expr: |
            max(up{role="learner"}) == 0
            or max(roam_scrape_up{role="learner"}) == 0
            or absent(roam_learner_updates_total)
          for: 1m
          labels:
            severity: critical
          annotations:
            summary: roam's learner is down
            description: >-
              The learner has not answered a scrape for 1 minute (or exports no
              roam_learner_updates_total): no updates, no new weights, no checkpoints.
              See its log (kubectl -n roam logs job/roam-learner, or runs/<run>/logs/learner.log).
        # Actors that stand still: crashed or wedged, or blocked on a learner that
        # stopped ingesting (back-pressure). A run that has ended also stops them.
        - alert: RoamNoEnvSteps
          expr: sum(increase(roam_env_steps_total[2m])) == 0
          labels:
            severity: warning
          annotations:
            summary: no environment steps for 2 minutes
            description: >-
              No actor has stepped its simulators for 2 minutes. Check the actors'
              and the inference server's health, and whether the learner still ingests
              (roam_learner_env_steps).
        # The learner trains on data from old policies: actors cannot keep up with
        # the published versions, or inference is not swapping weights in.
        - alert: RoamPolicyLagHigh
          expr: max(roam_policy_lag) > 20
          for: 5m
          labels:
            severity: warning
          annotations:
            summary: "policy lag {{ $value }} versions"
            description: >-
              The data the learner ingests was produced by a policy more than 20
              versions behind the newest published one for 5 minutes
              (learner.publish_every updates per version).
        # Messages refused on arrival (bad dimensions, non-finite or out-of-range
        # values, oversize, bad token): a misconfigured or faulty peer.
        - alert: RoamRejectedMessagesRising
          expr: sum by (reason) (rate(roam_rejected_messages_total[5m])) > 0
          for: 5m
          labels:
            severity: warning
          annotations:
            summary: "roam is rejecting messages ({{ $labels.reason }})"
            description: >-
              roam_rejected_messages_total{reason="{{ $labels.reason }}"} has been
              rising for 5 minutes: a peer sends what the gate refuses. The refusing
              role's log names the peer and the field.
