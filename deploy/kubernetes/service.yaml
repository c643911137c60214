apiVersion: v1
kind: Service
metadata:
  name: tandem
  labels: {app.kubernetes.io/name: tandem}
spec:
  selector: {app.kubernetes.io/name: tandem}
  sessionAffinity: ClientIP  # stored jobs live in the pod that took them
  ports:
    - {name: http, port: 80, targetPort: http}
