# The shared token, as an EXAMPLE: its value is empty, and both binaries refuse an empty token
# file ("the token file ... is empty"), so applying this file unchanged starts nothing that
# accepts connections. Create the real Secret instead:
#
#   kubectl create secret generic coevo-token --from-literal=token="$(head -c 24 /dev/urandom | base64)"
#
# or copy this file, put a long random value in `token`, and keep the copy out of version
# control.
apiVersion: v1
kind: Secret
metadata:
  name: coevo-token
type: Opaque
stringData:
  token: ""
