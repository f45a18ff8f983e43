# Stateless workers: scale with `kubectl scale deployment coevo-worker --replicas=N`. The
# grace period is longer than the drain timeout, so a stopped pod finishes its jobs.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: coevo-worker
spec:
  replicas: 4
  selector:
    matchLabels:
      app: coevo-worker
  template:
    metadata:
      labels:
        app: coevo-worker
    spec:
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
      volumes:
        - name: token
          secret:
            secretName: coevo-token
