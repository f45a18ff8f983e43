# The shared token (replace the value: `kubectl create secret generic coevo-token
# --from-literal=token=$(head -c 24 /dev/urandom | base64)` does the same).
apiVersion: v1
kind: Secret
metadata:
  name: coevo-token
type: Opaque
stringData:
  token: change-me
