apiVersion: v1
kind: Service
metadata:
  name: tandem
  labels: {app.kubernetes.io/name: tandem}
spec:
  selector: {app.kubernetes.io/name: tandem}  # no affinity: every pod reads the one job store
  ports:
    - {name: http, port: 80, targetPort: http}
