# One PostgreSQL for the jobs' store (jobs-db.yaml's URL points here): a StatefulSet of one pod
# with its own volume, behind a headless Service (tandem-postgres:5432). Not needed with an
# external PostgreSQL: point jobs-db.yaml at it and leave this file out.
apiVersion: v1
kind: Secret
metadata:
  name: tandem-postgres
  labels: {app.kubernetes.io/name: tandem-postgres}
type: Opaque
stringData:
  password: change-me  # the same as in jobs-db.yaml's URL
---
apiVersion: v1
kind: Service
metadata:
  name: tandem-postgres
  labels: {app.kubernetes.io/name: tandem-postgres}
spec:
  clusterIP: None  # headless: the name resolves to the pod
  selector: {app.kubernetes.io/name: tandem-postgres}
  ports:
    - {name: postgres, port: 5432, targetPort: postgres}
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: tandem-postgres
  labels: {app.kubernetes.io/name: tandem-postgres}
spec:
  serviceName: tandem-postgres
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: tandem-postgres}
  template:
    metadata:
      labels: {app.kubernetes.io/name: tandem-postgres}
    spec:
      automountServiceAccountToken: false
      terminationGracePeriodSeconds: 60
      securityContext:
        runAsNonRoot: true
        runAsUser: 999  # the image's postgres user
        runAsGroup: 999
        fsGroup: 999  # the volume is the server's
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: postgres
          image: postgres:15
          imagePullPolicy: IfNotPresent
          ports:
            - {name: postgres, containerPort: 5432}
          env:
            - {name: POSTGRES_USER, value: tandem}
            - {name: POSTGRES_DB, value: tandem}
            - name: POSTGRES_PASSWORD
              valueFrom:
                secretKeyRef: {name: tandem-postgres, key: password}
            - {name: PGDATA, value: /var/lib/postgresql/data/pgdata}  # below the volume's root
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            runAsNonRoot: true
            runAsUser: 999
            capabilities: {drop: [ALL]}
            seccompProfile: {type: RuntimeDefault}
          resources:
            requests: {cpu: 250m, memory: 256Mi}
            limits: {cpu: "1", memory: 1Gi}
          # pg_isready over TCP: the image's first-start initialisation listens on the socket
          # only, so the pod is ready once the real server is.
          startupProbe:
            exec: {command: [pg_isready, -h, 127.0.0.1, -U, tandem, -d, tandem]}
            periodSeconds: 2
            failureThreshold: 60
          readinessProbe:
            exec: {command: [pg_isready, -h, 127.0.0.1, -U, tandem, -d, tandem]}
            periodSeconds: 5
            timeoutSeconds: 3
          livenessProbe:
            exec: {command: [pg_isready, -h, 127.0.0.1, -U, tandem, -d, tandem]}
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 6
          lifecycle:
            # Kubernetes stops with SIGTERM, a smart shutdown that waits for the Tandem pods'
            # pooled connections past the grace period; a fast one ends them and checkpoints.
            preStop:
              exec: {command: [sh, -c, 'pg_ctl stop -D "$PGDATA" -m fast -w -t 50']}
          volumeMounts:
            - {name: data, mountPath: /var/lib/postgresql/data}
            - {name: run, mountPath: /var/run/postgresql}
            - {name: tmp, mountPath: /tmp}
            - {name: shm, mountPath: /dev/shm}
      volumes:
        - name: run
          emptyDir: {sizeLimit: 1Mi}
        - name: tmp
          emptyDir: {sizeLimit: 64Mi}
        - name: shm  # parallel queries' shared memory (the runtime's default /dev/shm is 64 MiB)
          emptyDir: {medium: Memory, sizeLimit: 256Mi}
  volumeClaimTemplates:
    - metadata:
        name: data
        labels: {app.kubernetes.io/name: tandem-postgres}
      spec:
        accessModes: [ReadWriteOnce]
        resources:
          requests: {storage: 10Gi}
