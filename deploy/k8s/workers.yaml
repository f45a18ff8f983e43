# Stateless workers, as a work-queue Job: `parallelism` pods run at once (change it with
# `kubectl patch job coevo-worker -p '{"spec":{"parallelism":N}}'`); each exits 0 when the
# coordinator says the study is complete, and the Job then ends Completed with the
# coordinator. Until a pod has succeeded, a pod that fails, or is drained before the end
# (exit 75), is started again; once one has (a work queue: the first success says the work is
# done), the Job starts no new pods and completes when the running ones have ended.
# A pod that missed the end (cut off from the coordinator when the study completed, and the
# finished coordinator's wait for it, --linger-secs, ran out) leaves once the coordinator has
# been unreachable for 30 minutes, and succeeds (exit 0), so the Job completes instead of
# restarting it for ever. A coordinator pod that is replaced comes back well within that; a
# pod cut off mid-study for as long also succeeds, and from then on the Job replaces no pod
# (the study goes on with the others). Should the coordinator be down for longer, the
# workers leave: start them again with `kubectl replace --force -f deploy/k8s/workers.yaml`.
# Without --threads a worker runs one slot per CPU of its limit (cgroup cpu.max); requests
# equal limits, so the slots are the CPUs it gets.
# The grace period is longer than the drain timeout, so a stopped pod finishes its jobs.
apiVersion: batch/v1
kind: Job
metadata:
  name: coevo-worker
spec:
  parallelism: 4
  backoffLimit: 100
  template:
    metadata:
      labels:
        app: coevo-worker
    spec:
      restartPolicy: OnFailure
      terminationGracePeriodSeconds: 90
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
      containers:
        - name: worker
          image: coevo:latest
          imagePullPolicy: IfNotPresent
          args:
            - --coordinator
            - http://coevo-coordinator:50051
            - --token-file
            - /secrets/token
            - --health-listen
            - 0.0.0.0:50052
            - --drain-timeout-secs
            - "60"
            # A worker stopped before the study is complete (eviction, a node drain) fails,
            # so the Job replaces it: only the study's end (or a coordinator gone for 30
            # minutes, see above) makes a pod succeed.
            - --exit-code-on-stop
            - "75"
            - --coordinator-gone-secs
            - "1800"
            - --exit-code-on-gone
            - "0"
          ports:
            - containerPort: 50052
              name: health
          livenessProbe:
            grpc:
              port: 50052
              service: liveness
            periodSeconds: 10
          readinessProbe:
            grpc:
              port: 50052
            periodSeconds: 5
          volumeMounts:
            - name: token
              mountPath: /secrets
              readOnly: true
          resources:
            requests:
              cpu: "4"
              memory: 512Mi
            limits:
              cpu: "4"
              memory: 512Mi
      volumes:
        - name: token
          secret:
            secretName: coevo-token
