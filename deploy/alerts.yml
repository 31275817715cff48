# Prometheus alerting rules for chango (deploy/README.md, "Alerts").
# Load with `rule_files: [/etc/prometheus/chango-alerts.yml]` in a
# Prometheus that scrapes every replica's /metrics under job="chango".
# Every metric named here is one the service exports (tests/alerts.rs
# checks that against a live /metrics; `promtool check rules` in CI).
# Thresholds are starting points: tune them to the launch's timeline.
groups:
  - name: chango
    rules:
      - alert: ChangoScrapeFailing
        expr: up{job="chango"} == 0
        for: 1m
        labels: { severity: page }
        annotations:
          summary: "chango replica {{ $labels.instance }} does not answer /metrics"
          description: "Prometheus cannot scrape {{ $labels.instance }} for 1 minute: the process is down or its port unreachable. /metrics answers within 1 s even while the store is down, so this is the process or the network."

      - alert: ChangoStoreDown
        expr: chango_store_up == 0
        for: 30s
        labels: { severity: page }
        annotations:
          summary: "chango {{ $labels.replica }}: the {{ $labels.backend }} store is down"
          description: "The store did not answer /metrics' questions within 0.8 s for 30 s. Writes are answered 503 + Retry-After; the service recovers by itself once the store is back (deploy/README.md, store outages)."

      - alert: ChangoNotReady
        expr: chango_ready == 0
        for: 1m
        labels: { severity: page }
        annotations:
          summary: "chango {{ $labels.replica }} is not ready"
          description: "Readiness lost for 1 minute (store down or held down by the breaker, a design worker dead, or no mission loaded); /readyz names which."

      - alert: ChangoWorkerDied
        expr: chango_workers_alive < chango_workers
        for: 1m
        labels: { severity: page }
        annotations:
          summary: "chango {{ $labels.replica }}: {{ $value }} design workers alive, fewer than configured"

      - alert: ChangoLaunchQueueNearCap
        expr: max(chango_launch_queue_depth_max) >= 0.8 * min(chango_launch_queue_cap)
        for: 2m
        labels: { severity: warn }
        annotations:
          summary: "a launch has {{ $value }} designs queued, at 80 % of max_queued_per_launch"
          description: "Past the cap new design posts for that launch are answered 429 launch_queue_full. Add workers or replicas, or find the client posting in a loop."

      - alert: ChangoDesignTurnaroundSlow
        expr: histogram_quantile(0.9, sum by (le) (rate(chango_design_turnaround_seconds_bucket[15m]))) > 120
        for: 10m
        labels: { severity: warn }
        annotations:
          summary: "90 % of designs take over {{ $value | humanizeDuration }} from post to version"
          description: "Design turnaround (posted to stored, queueing included) over 120 s at the 90th percentile for 10 minutes. Compare chango_design_duration_seconds (time on a worker): if that is normal, designs are waiting in the queue."

      - alert: ChangoFailedLoginBurst
        expr: sum(increase(chango_auth_failures_total[5m])) > 30
        labels: { severity: warn }
        annotations:
          summary: "{{ $value }} refused tokens in 5 minutes"
          description: "Failed logins and bearer tokens over 30 in 5 minutes, from any address: someone is guessing tokens, or a client has a stale one. The service's log names each address (warnings \"unknown bearer token refused\" and the login form's)."

      - alert: ChangoClientsThrottled
        expr: sum(increase(chango_auth_throttled_total[5m])) > 0
        labels: { severity: warn }
        annotations:
          summary: "{{ $value }} requests answered 429 for failed tokens in 5 minutes"
          description: "An address failed more than 5 tokens and is being throttled (exponential back-off, up to 60 s)."
