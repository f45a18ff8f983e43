# The coordinator: one pod with a volume for the database, and a Service the workers dial.
# A restarted pod resumes the study from its volume (--resume once the database exists).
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
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: coevo-coordinator
spec:
  serviceName: coevo-coordinator
  replicas: 1
  selector:
    matchLabels:
      app: coevo-coordinator
  template:
    metadata:
      labels:
        app: coevo-coordinator
    spec:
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
                  --local-threads 0 --token-file /secrets/token --drain-timeout-secs 60
              else
                exec coevo study --preset paper --runs 10 --seed 1 --db /data/study.sqlite \
                  --listen 0.0.0.0:50051 --local-threads 0 --token-file /secrets/token \
                  --drain-timeout-secs 60
              fi
          ports:
            - containerPort: 50051
              name: grpc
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
      volumes:
        - name: token
          secret:
            secretName: coevo-token
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 20Gi
