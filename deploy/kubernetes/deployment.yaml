# Tandem: one container per pod; replicas behind the Service share the load (each pod plans on
# its own; see README "Access" and "Docker"). The jobs' store is one PostgreSQL for all of them
# (TANDEM_JOBS_DB, from the Secret tandem-jobs-db: jobs-db.yaml), so any pod answers for any job.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: tandem
  labels: {app.kubernetes.io/name: tandem}
spec:
  replicas: 2
  selector:
    matchLabels: {app.kubernetes.io/name: tandem}
  template:
    metadata:
      labels: {app.kubernetes.io/name: tandem}
    spec:
      automountServiceAccountToken: false
      terminationGracePeriodSeconds: 45  # > TANDEM_DEADLINE + 2: a plan in flight finishes
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: tandem
          image: tandem:latest
          imagePullPolicy: IfNotPresent
          ports:
            - {name: http, containerPort: 8000}
          env:
            - {name: TANDEM_WORKERS, value: "1"}       # scale with replicas, one core each
            - {name: TANDEM_PLAN_THREADS, value: "1"}
            - {name: TANDEM_QUEUE_SIZE, value: "8"}
            - {name: TANDEM_DEADLINE, value: "30"}
            - name: TANDEM_API_KEYS                    # sha256:<hex>[,sha256:<hex>]
              valueFrom:
                secretKeyRef: {name: tandem-api-keys, key: api-keys, optional: true}
            - name: TANDEM_JOBS_DB                     # postgresql+psycopg://user:password@host/db
              valueFrom:
                secretKeyRef: {name: tandem-jobs-db, key: url}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            runAsNonRoot: true
            runAsUser: 10001
            capabilities: {drop: [ALL]}
            seccompProfile: {type: RuntimeDefault}
          resources:
            requests: {cpu: "1", memory: 768Mi}
            limits: {cpu: "2", memory: 2Gi}
          startupProbe:
            httpGet: {path: /readyz, port: http}
            periodSeconds: 1
            failureThreshold: 30
          readinessProbe:
            httpGet: {path: /readyz, port: http}
            periodSeconds: 5
            timeoutSeconds: 2
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 10
            timeoutSeconds: 2
            failureThreshold: 3
          volumeMounts:
            - {name: tmp, mountPath: /tmp}
      volumes:
        - name: tmp
          emptyDir: {medium: Memory, sizeLimit: 64Mi}
