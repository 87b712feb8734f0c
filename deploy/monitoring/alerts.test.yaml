# `promtool test rules` for alerts.yaml: each alert fires on the series that should
# trigger it and stays quiet before. telemetry/tests/monitoring.rs writes the rules of
# alerts.yaml (its `spec:`) to roam.rules.yaml beside a copy of this file and runs it.
rule_files:
  - roam.rules.yaml
evaluation_interval: 15s
tests:
  # The learner pod stops answering at 45 s: firing 1 minute later.
  - interval: 15s
    input_series:
      - series: 'up{role="learner", instance="roam-learner-0"}'
        values: '1 1 1 0x20'
      - series: 'roam_learner_updates_total{role="learner"}'
        values: '0+10x3 30x20'
    alert_rule_test:
      - eval_time: 1m
        alertname: RoamLearnerDown
        exp_alerts: []
      - eval_time: 3m
        alertname: RoamLearnerDown
        exp_alerts:
          - exp_labels:
              severity: critical
            exp_annotations:
              summary: roam's learner is down
              description: "The learner has not answered a scrape for 1 minute (or exports no roam_learner_updates_total): no updates, no new weights, no checkpoints. See its log (kubectl -n roam logs job/roam-learner, or runs/<run>/logs/learner.log)."
  # `orchestrator up`: the learner child is up, then its scrape fails.
  - interval: 15s
    input_series:
      - series: 'roam_scrape_up{role="learner", instance="learner"}'
        values: '1x4 0x20'
      - series: 'roam_scrape_up{role="actor", instance="actor-0"}'
        values: '1x24'
      - series: 'roam_learner_updates_total'
        values: '0+10x24'
    alert_rule_test:
      - eval_time: 1m
        alertname: RoamLearnerDown
        exp_alerts: []
      - eval_time: 4m
        alertname: RoamLearnerDown
        exp_alerts:
          - exp_labels:
              severity: critical
            exp_annotations:
              summary: roam's learner is down
              description: "The learner has not answered a scrape for 1 minute (or exports no roam_learner_updates_total): no updates, no new weights, no checkpoints. See its log (kubectl -n roam logs job/roam-learner, or runs/<run>/logs/learner.log)."
  # Actors step until 2 min, then stand still.
  - interval: 15s
    input_series:
      - series: 'roam_env_steps_total{instance="actor-0"}'
        values: '0+100x8 800x20'
      - series: 'roam_env_steps_total{instance="actor-1"}'
        values: '0+50x8 400x20'
      - series: 'roam_learner_updates_total'
        values: '0+10x28'
    alert_rule_test:
      - eval_time: 3m
        alertname: RoamNoEnvSteps
        exp_alerts: []
      - eval_time: 4m15s
        alertname: RoamNoEnvSteps
        exp_alerts:
          - exp_labels:
              severity: warning
            exp_annotations:
              summary: no environment steps for 2 minutes
              description: "No actor has stepped its simulators for 2 minutes. Check the actors' and the inference server's health, and whether the learner still ingests (roam_learner_env_steps)."
  # Lag 2 versions, then 30 from 2 min 45 s on: pending for 5 minutes, then firing.
  - interval: 15s
    input_series:
      - series: 'roam_policy_lag{role="learner"}'
        values: '2x10 30x40'
      - series: 'roam_learner_updates_total'
        values: '0+10x50'
    alert_rule_test:
      - eval_time: 6m
        alertname: RoamPolicyLagHigh
        exp_alerts: []
      - eval_time: 9m
        alertname: RoamPolicyLagHigh
        exp_alerts:
          - exp_labels:
              severity: warning
            exp_annotations:
              summary: "policy lag 30 versions"
              description: "The data the learner ingests was produced by a policy more than 20 versions behind the newest published one for 5 minutes (learner.publish_every updates per version)."
  # Non-finite batches keep arriving from 2.5 minutes on; the 3 old dimension
  # rejections do not rise and stay quiet.
  - interval: 15s
    input_series:
      - series: 'roam_rejected_messages_total{reason="non_finite", role="learner"}'
        values: '0x10 0+5x40'
      - series: 'roam_rejected_messages_total{reason="dimension", role="learner"}'
        values: '3x50'
      - series: 'roam_learner_updates_total'
        values: '0+10x50'
    alert_rule_test:
      - eval_time: 2m
        alertname: RoamRejectedMessagesRising
        exp_alerts: []
      - eval_time: 9m
        alertname: RoamRejectedMessagesRising
        exp_alerts:
          - exp_labels:
              severity: warning
              reason: non_finite
            exp_annotations:
              summary: "roam is rejecting messages (non_finite)"
              description: "roam_rejected_messages_total{reason=\"non_finite\"} has been rising for 5 minutes: a peer sends what the gate refuses. The refusing role's log names the peer and the field."
