# Planning is CPU-bound: add replicas when the pods' CPU runs hot.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: tandem
spec:
  scaleTargetRef: {apiVersion: apps/v1, kind: Deployment, name: tandem}
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target: {type: Utilization, averageUtilization: 70}
