# The coordinator: a Job (one pod) that runs the study and ends Completed when it is done, a
# volume for the database, and a Service the workers dial. A pod that fails, or is stopped
# (SIGTERM: eviction, a node drain) before the study is complete, exits non-zero
# (--exit-code-on-stop 75, after storing the results in flight), so the Job starts it again
# and it resumes the study from its volume (--resume once the database exists); a study that
# is already complete ends at once. Delete the Job (and the worker Job)
# to start another study; the volume keeps the database until its claim is deleted.
# One coordinator per database: the claim is ReadWriteOncePod (ReadWriteOnce lets two pods on
# one node mount it) and a replacement pod is started only once the old one has terminated
# (podReplacementPolicy: Failed), so a pod that drains is never joined by a second coordinator;
# coevo itself refuses a second one too (it locks /data/study.sqlite.lock while it runs).
apiVersion: v1
kind: Service
metadata:
  name: coevo-coordinator
spec:
  selector:
    app: coevo-coordinator
  ports:
    - name: grpc
      port: 50051
      targetPort: 50051
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: coevo-data
spec:
  accessModes: ["ReadWriteOncePod"]
  resources:
    requests:
      storage: 20Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: coevo-coordinator
spec:
  # Restarts of a failed coordinator resume the study; after this many it is left failed.
  backoffLimit: 10
  podReplacementPolicy: Failed
  template:
    metadata:
      labels:
        app: coevo-coordinator
    spec:
      restartPolicy: OnFailure
      # SIGTERM stops leasing and waits up to --drain-timeout-secs for the results in flight.
      terminationGracePeriodSeconds: 90
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      containers:
        - name: coordinator
          image: coevo:latest
          imagePullPolicy: IfNotPresent
          command: ["/bin/sh", "-c"]
          args:
            - |
              if [ -s /data/study.sqlite ]; then
                exec coevo study --resume --db /data/study.sqlite --listen 0.0.0.0:50051 \
                  --local-threads 0 --token-file /secrets/token --drain-timeout-secs 60 \
                  --exit-code-on-stop 75
              else
                exec coevo study --preset paper --runs 10 --seed 1 --db /data/study.sqlite \
                  --listen 0.0.0.0:50051 --local-threads 0 --token-file /secrets/token \
                  --drain-timeout-secs 60 --exit-code-on-stop 75
              fi
          ports:
            - containerPort: 50051
              name: grpc
          # The coordinator's gRPC health service (on its job port, no token needed).
          readinessProbe:
            grpc:
              port: 50051
            periodSeconds: 5
          livenessProbe:
            grpc:
              port: 50051
            # Opening and checking a large database before serving may take a while.
            initialDelaySeconds: 30
            periodSeconds: 20
            failureThreshold: 6
          volumeMounts:
            - name: data
              mountPath: /data
            - name: token
              mountPath: /secrets
              readOnly: true
          resources:
            requests:
              cpu: "1"
              memory: 1Gi
            limits:
              cpu: "1"
              memory: 1Gi
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: coevo-data
        - name: token
          secret:
            secretName: coevo-token
